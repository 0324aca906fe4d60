"""Studies of the MAV task: analysis probes of trained policies, the sensor and the controller.

Each is a module with a command line, run as ``python -m mav_nav.studies <name> [args]`` (or
``python -m mav_nav.studies`` for the list); the JSON each one made for the record is under
``studies/results/``. They sit above the experiment layer and nothing imports them.
"""
