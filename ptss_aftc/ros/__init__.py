"""The ROS adapters of the controller side: the controller node, the scenario driver,
``loading_test`` (its bag tap and watches), QoS, parameter declaration, the spin loop,
real-time settings."""
