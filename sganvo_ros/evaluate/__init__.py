"""Evaluation with the metrics of the published tables (the paper's Tables II-V).

``trajectory`` (KITTI devkit t_rel/r_rel, ATE, RPE), ``alignment`` (none, scale, 6dof,
7dof), ``snippets`` (SfMLearner snippet ATE), ``depth`` (Eigen protocol), ``plots`` and
``cli`` (``sganvo-eval``). Runs without torch or ROS.
"""
