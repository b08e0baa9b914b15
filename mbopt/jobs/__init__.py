"""The applications of the models, one package per CLI job, all of one shape.

Each job ``mbopt.jobs.<job>`` has a ``scenario`` module (its file schema, a
validated frozen scenario dataclass and its loader) and a ``run`` module (the
runner and a result with ``to_dict()``); :mod:`mbopt.jobs.report` adds the common
header (``mbopt_version``, ``command``, ``status``) and writes strict JSON. The
command-line interface only parses arguments and prints what a job returns.
"""
