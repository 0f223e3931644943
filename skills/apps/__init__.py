"""The applications: what the command-line tools run (an insertion, teaching, training, the
studies, benchmarks, a run on a Franka), on the foundations and the skill's layers below."""
