"""The models layer: the robots, the camera and the desired paths the controller and the plants
are built from. It imports only the base modules of :mod:`avservo` (``_errors``, ``_convert``,
``_strict``, ``ranges``, the ``_core`` extension) and itself.

- :mod:`~avservo.models.robot`: the paper's 3-joint arm (:class:`avservo.Anthropomorphic3`);
- :mod:`~avservo.models.camera`: the pinhole camera of the paper (:class:`avservo.Camera`);
- :mod:`~avservo.models.trajectory`: the desired image path (:class:`avservo.Circle`);
- serial chains (:class:`avservo.SerialChain`): :mod:`~avservo.models.chain` (the chain), its
  parts (:mod:`~avservo.models.parts`), geometry (:mod:`~avservo.models.geometry`) and physical
  inertias (:mod:`~avservo.models.inertia`); its inputs: URDF (:mod:`~avservo.models.urdf`,
  :mod:`~avservo.models.urdf_tree`), MJCF (:mod:`~avservo.models.mjcf`,
  :mod:`~avservo.models.mjcf_tree`), DH tables (:mod:`~avservo.models.dh`), the robot files'
  size and time limits (:mod:`~avservo.models.files`); the presets (:mod:`~avservo.models.arms`)
  and seeded random arms (:mod:`~avservo.models.random_arm`).
"""
