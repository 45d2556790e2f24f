"""System identification of the motors from the robot's own run folders (`hiwalk-sysid`, docs/sysid.md).

With mujoco.sysid: `parameters` declares what is fitted (per motor model: armature, damping, friction loss, gain,
delay) as its Parameters with bounds and spec modifiers, `runs` reads the run folders into its trajectories,
`rollouts` simulates the hung robot under the logged targets, `residuals` compares the simulation with the log,
`identify` runs its optimiser and its confidence intervals, `report` writes identified.yaml and the plots. A walking
run instead: `walking` turns its contact-free cycles into an inverse-dynamics regression, `stepping` steps each
joint's PD inside a cycle, `walking_fit` fits it with the same optimiser. Every module but `runs` and `stepping`
loads MuJoCo; `hiwalk.sysid.cli` imports them after parsing its arguments.
"""
