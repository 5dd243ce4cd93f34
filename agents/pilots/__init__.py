"""Acting: policies that turn a frame into a command (learned, scripted, shipped), and named
access to observation fields. Used by the agent process and by in-process evaluation.
"""
