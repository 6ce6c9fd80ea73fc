"""The campaign: the whole 1977-80 test program, flight by flight, beside the report.

An orchestrator above the stages (it calls their library ``run`` functions and
:func:`navsim.simulate.simulate`), below :mod:`pipeline.commands` and the CLI:

- :mod:`pipeline.campaign.flights`: a row of the campaign file
  (:mod:`reference.campaign`) becomes a flight plan;
- :mod:`pipeline.campaign.runner`: every selected row and seed simulated and reduced
  into its own flight folder, on dask.distributed;
- :mod:`pipeline.campaign.summary` and :mod:`pipeline.campaign.figures`: the program's
  tables and figures, simulated beside the report's.
"""
