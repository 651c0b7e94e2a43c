"""The robot of issue 12: motor babbling, its own models, spoken commands, in a MuJoCo table top.

* :mod:`mirrorsim.robot.body` - babbling in the table world and the learned forward
  kinematics; reaching by inverse kinematics (message passing) on the learned network;
* :mod:`mirrorsim.robot.commands` - the lexicon, understanding a command through the
  dialogue (yes/no questions answered by an oracle), the verbs ``push`` and ``touch``;
* :mod:`mirrorsim.robot.episode` - scripted episodes and their report;
* :mod:`mirrorsim.robot.cli` - ``mirrorsim robot run``.

The world itself is :mod:`mirrorsim.sim.table_world`.
"""
