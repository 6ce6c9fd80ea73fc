"""The Tetrad sensor assembly: four gyros and four accelerometers in the ortho-skew
arrangement (three orthogonal, one skew along (1, 1, 1)/sqrt(3)).

- :mod:`~tetradcore.assembly.calibration`: sensor axes, count weights, biases and
  scale factors as the navigator believes them (the tape header's calibration);
- :mod:`~tetradcore.assembly.compensation`: counts -> compensated angle / velocity
  increments (CPU1's compensation, re-done on the ground by MYGRAF and the failure study);
- :mod:`~tetradcore.assembly.redundancy`: least-squares combination, parity residual,
  window sums and the voting thresholds.
"""
