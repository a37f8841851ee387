"""The ROS adapters of the controller side: the controller node, the scenario driver,
``loading_test``, QoS, parameter declaration, spinning, real-time settings."""
