"""The filters: ``poses[t]`` uses the data up to step t.

- :mod:`.ekf` (EKF-SLAM) with its algebra on the block structure (:mod:`.ekf_updates`) and the
  dense filterpy reference it equals (:mod:`.ekf_reference`);
- :mod:`.iekf`, the iterated EKF;
- :mod:`.fastslam` (FastSLAM 1.0 and 2.0) with its particle tools (:mod:`.particle_tools`).
"""
