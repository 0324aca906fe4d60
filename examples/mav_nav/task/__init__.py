"""The task layer: the gymnasium env on top of the simulator, its observation, reward and action map,
the scripted baseline and batched evaluation."""
