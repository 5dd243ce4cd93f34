"""Learning and acting: policies, the acting process, trainers, evaluators, visualiser."""
