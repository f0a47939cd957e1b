"""The paper's experiments: the registry that binds each to its scenario, report, command-line options,
presets and the paper's numbers (``registry``), and the one-command reproduction (``reproduce``).

The top of the library's layers: it imports scenarios, experiments and reports; only the CLI imports it.
"""
