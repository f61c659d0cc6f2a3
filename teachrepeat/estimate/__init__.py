"""State estimation: the dual EKF and the tilt filters over the articulated rover's models. Pure.

Where to look:

* ``fusion.py``   — :class:`~.fusion.RoverEstimator`, the façade the loop talks to;
* ``config.py``   — the profile mapped to filter parameters, in one place;
* ``routing.py``  — which update each reading makes (gates, fix ages, windows);
* ``learning.py`` — the parameter filter's learning rules (odometry scale, compass bias, gyro bias, pot);
* ``output.py``   — the named :class:`~.output.Estimate`, the glide, the consider covariance;
* ``ekf.py``      — the state filter core; ``params.py`` — the parameter filter;
* ``models.py``   — motion and measurement models with their Jacobians;
* ``tilt.py``     — roll and pitch from each IMU; ``heading.py`` — compass heading, levelling.
"""
