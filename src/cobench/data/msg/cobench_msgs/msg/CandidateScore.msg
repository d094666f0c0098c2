# How one candidate role scored (cobench.planning.scoring.CandidateScore).

string role                 # the role's task tree node id
SkillForces[] skills        # the scored skills, in tree order, with the force at each keyframe
float64 score               # the keyframe forces aggregated (0 with no keyframe)
float64 desirability        # +score (student, instructor) or -score (peer)
