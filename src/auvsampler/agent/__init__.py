"""A vehicle's brain: per-cell aggregation, the decision core and the peer-exchange policy
(what each peer still lacks, acknowledgements, resends, silence); it knows no transport."""
