"""What ``acs-evaluator`` measures at run time: the paper's Table-1 episode metrics from the
frame stream, bounded episode logs and running totals, per-run reports and whether an
evaluation is complete.
"""
