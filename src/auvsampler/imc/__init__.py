"""IMC: the vehicle link (an imcpy actor), message helpers, LSF logs, the peer codec and its
HistoricData carrier, and the built-in vehicle (FollowReference and kinematics)."""
