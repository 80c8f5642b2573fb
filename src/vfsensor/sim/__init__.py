"""The MuJoCo world of the paper's experiments: robot, scene, agents, sensors."""
