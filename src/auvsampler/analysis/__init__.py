"""Post-mission figures, reports and comparisons of run folders."""
