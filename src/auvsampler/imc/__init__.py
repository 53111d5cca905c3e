"""IMC: the vehicle link (an imcpy actor), message helpers, LSF logs, the peer codec and its
HistoricData carrier (with the same messages as light objects for in-process carriers), and the
built-in vehicle (FollowReference and kinematics)."""
