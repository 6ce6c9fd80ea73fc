"""navsim: the airborne side of the Tetrad flight tests, as a library.

It flies a flight plan (or a motion-table profile) and produces what the aircraft
recorded; the ground stages (:mod:`pipeline`) reduce its tapes.

- :mod:`~navsim.plans`: flight plans, TOML files; the built-in ones are the files of
  the package folder ``navsim/plans/`` (:func:`navsim.plans.builtin_plans`);
- :mod:`~navsim.truth`: the exact truth trajectory (``trajectory``: piecewise quintics
  and their sensor increments; ``flight``: helicopter flight dynamics from the legs;
  ``motion_table``: laboratory profiles; ``kernel``: numba kernels; ``build``:
  :func:`~navsim.truth.build_trajectory`, plan to trajectory);
- :mod:`~navsim.sensors`: the ortho-skew sensor assembly (counts with errors);
- :mod:`~navsim.cpu1`: the navigation computer CPU1 (``computer``:
  :func:`~navsim.cpu1.run_cpu1`; ``align``, ``navigate``; ``loop``: the numba frame
  loop on named input and output structures; ``kernel``: rotation kernels);
- :mod:`~navsim.recorder`: the recording computer CPU2, one run to tape values;
- :mod:`~navsim.dme`: the DME receiver; :mod:`~navsim.timecode`: the UTC time code;
- :mod:`~navsim.tapefaults`: the tape-fault presets;
- :mod:`~navsim.simulate`: :func:`~navsim.simulate.simulate`, a plan end to end to
  ``tape.tap``, ``truth.parquet`` and ``plan.toml``.

The tape format itself is :mod:`tapeformat`'s; constants, the Earth model and the
sensor assembly's calibration, compensation and redundancy are :mod:`tetradcore`'s.
"""
