"""Studies: the paper's comparisons of data mixtures, each a config file run by one command.

A study (``configs/studies/NAME.yaml``, :class:`~xembody.studies.config.StudyConfig`) names
the datasets to record in the simulator (once, shared by every arm), its arms (mixtures of
those datasets and model or training settings), the training budget and the evaluation (tasks,
episodes, seeds: the same for every arm). ``xembody study NAME``
(:func:`~xembody.studies.runner.run_study`) records, trains each arm, evaluates each checkpoint
and writes ``runs/studies/NAME/`` (results.json, results.md, plots, videos, study.log),
resumable at arm granularity. docs/studies.md describes the format and the rules.

Modules: ``config`` (StudyConfig: the whole study, its checks, loading and listing), ``parts``
(Recording, Arm, Evaluation, EmbeddingProbe), ``trees`` (deep merge and dotted keys of the
``train`` sections), ``run_folder`` (the run folder's files, lock and fingerprints),
``recordings`` (the recordings cache), ``runner`` (what each arm needs, and running it) and
``report`` (results.md and the plots).
"""
