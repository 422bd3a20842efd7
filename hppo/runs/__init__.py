"""Run folders: the command line beside every result, never-overwrite checks, tracking,
resource estimates, the sweep objective and signal handling.
"""
