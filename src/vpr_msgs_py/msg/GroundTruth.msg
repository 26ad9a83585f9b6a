# Which reference ids count as a correct match for one query image of a dataset.
#
# Written by vpr-import into a dataset bag, one message per query, on /vpr/ground_truth.
# The header stamp equals the stamp of the query image it belongs to.
std_msgs/Header header

# Index of the query in its dataset (0-based).
uint32 query_index

# Reference map the ids index into.
string reference_set

# Every reference id that counts as correct for this query (a tolerance window); empty = no match exists.
uint32[] correct_ids
