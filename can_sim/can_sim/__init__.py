"""can_sim: MuJoCo simulator core of the CAN stack."""
