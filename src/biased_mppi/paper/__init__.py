"""The paper's reproduction, on top of the library (which imports nothing from here):

  ``scenarios``           plant + model + cost + proposals + metrics per experiment
  ``reports``             an experiment folder's table and figures, report.html; ``stats``
  ``plotting``            the experiments' figures
  ``predictor_training``  the canal experiment's learned predictor: dataset (canal episodes) and training
  ``durations``           how long a campaign will take (``data/run_seconds.json``)
  ``ros``                 the thrown-box experiment through ROS 2 (simulator, campaign)
  ``registry``            one ``Experiment`` per experiment: scenario, report, options, presets, the paper's numbers
  ``reproduce``           the one-command reproduction
  ``cli``                 the campaign commands, ``train-predictor``, ``reproduce``, ``report``, ``merge``

Only the command line's entry point (``biased_mppi.cli``) imports it.
"""
