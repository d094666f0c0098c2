# A cobench planner's decision: what it decided, why, and from which numbers
# (cobench.planning.Decision; /planner/decision carries the same as JSON).

std_msgs/Header header      # stamp: the observation's time; frame_id: empty (no frame)
string agent                # the deciding agent, e.g. "robot"
string mode                 # the planner's mode: student, peer or instructor
string action               # wait, claim, continue, abort, halt, resume, teach or complete
string role                 # the task tree node id of the role acted on; empty: none
string skill                # the skill node acted on (started, taught, completed); empty: none
string reason               # one sentence saying why, with the numbers compared
CandidateScore[] scores     # every candidate scored (the instructor: its lesson), in tree order
string[] threshold_names    # the planner parameters this mode compares against...
float64[] threshold_values  # ...and their values, in the same order
string aggregation          # how a candidate's keyframe forces make its score: max or mean
uint32 lookahead            # how many next unfinished skills of a role are scored
