"""Experiment framework: YAML configs, the command line, Rerun recordings, figures."""
