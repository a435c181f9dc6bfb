# Ground-truth T_c_cs through the same PBVS law (upper bound of any PBVS estimator).
_target_: vs_lightning.servo.controllers.OracleController
name: oracle
gain: 0.25
