"""The paper's reports: tables and figures of an experiment's results folder (on top of ``paper.plotting``,
``paper.scenarios`` and ``experiments``); ``stats``: medians, IQRs, contrasts and Markdown tables."""
