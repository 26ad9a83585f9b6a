# The ensemble's decision for one query image.
#
# The header is the query image's header: header.stamp identifies the frame.
std_msgs/Header header

# The matched reference id, or -1 when no decision was made (too few ballots).
int64 reference_id

# Confidence of the decision in [0, 1]; its meaning depends on the rule (see the README's rule table).
float32 confidence

# Name of the voting rule that decided (for example "condorcet").
string rule

# Reference map the ids index into, as in the ballots.
string reference_set

# Techniques whose ballots were counted.
string[] voters

# Expected techniques whose ballot did not arrive before the decision.
string[] missing

# The fused ranking, best first (ranking[0] == reference_id when a decision was made).
uint32[] ranking

# The rule's score of each ranked id, same length as ranking, higher = better.
float32[] ranking_scores

# Seconds from the arrival of the frame's first ballot to the decision.
float32 decision_latency
