"""
The control core: pure numpy and Pinocchio, no ROS imports.

The URDF reader (``urdf``) and the robot model built from it (``model``), the differential drive
(``diff_drive``), the actuator models (``actuators``), spatial algebra (``spatial``), Zhu's
regressors (``regressor``), the VDC recursion (``vdc``) and its plain reference implementation
(``vdc_reference``), adaptation bounds and projection (``adaptation``), gain sets (``gains``),
baselines (``baselines``), the Pinocchio plant (``plant``), the controller factory
(``controllers``) and the sampled-data stability analysis (``sampled_stability``). The
equations are in docs/vdc_math.md.
"""
