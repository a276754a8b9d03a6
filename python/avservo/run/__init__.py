"""The run layer: one scenario (:func:`avservo.simulate`), many (:func:`avservo.simulate_many`,
:func:`avservo.sweep`), a comparison of controllers (:func:`avservo.compare`), and what a run
returns (:class:`avservo.SimResult`, what its estimates learnt: :mod:`avservo.run.learning`).

A run reads top to bottom: :mod:`.prepare` validates the scenario and resolves the controller
and plant, the design layer's stability check runs (:mod:`avservo.design.stiffness`),
:mod:`.loops` calls the core's loop, and the arrays become a :class:`avservo.SimResult`.
"""
