"""Decoding one run of a flight tape into STATE, FAST and the quality report, one module per job.

- :mod:`pipeline.decode.times`: navigation time of every block and DME tag (time code,
  MTIME, midnight), the unwrapped block counter;
- :mod:`pipeline.decode.state`: the STATE columns and the scaled header (header.json);
- :mod:`pipeline.decode.fast`: the FAST columns, raw sums repaired and unwrapped
  (:mod:`pipeline.fastrepair`), and their repair report;
- :mod:`pipeline.decode.report`: decode.json as records (dataclasses) and the
  quality counts of the provenance;
- :mod:`pipeline.decode.output`: the atomic writes of a run's files.

The stage that chains them is :func:`pipeline.fltst.run`.
"""
