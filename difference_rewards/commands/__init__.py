"""The console commands, each a thin layer over the packages that do the work:
``train`` (dr-train), ``sweep`` (dr-sweep), ``figures`` (dr-figures), ``factoredness``
(dr-factoredness); dr-tracking-server is ``tracking.server``, dr-deploy ``dr_deploy.cli``."""
