"""The configuration layer: what a run is, as plain dataclasses users read, print, copy and
edit (:class:`avservo.Scenario`, :class:`avservo.Sampling`, the chain's gains, bounds, estimate
and null-space objective, the baselines), validated into the core's dict form when a run
starts."""
