# One node of a task tree (cobench.tasks): its place in the tree and its state.

string id                   # the node id, unique in the tree
string name                 # what people call it
string kind                 # sequence, parallel (composites) or skill (a leaf)
string skill                # the skill a leaf runs; empty for a composite
string status               # available, claimed, active, done or failed
string owner                # the agent that owns it; empty: nobody
string[] preconditions      # node ids that must be done before it may start
string parent               # the parent's id; empty for the root
string[] children           # the children's ids, in order
