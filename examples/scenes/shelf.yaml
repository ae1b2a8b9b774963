# The simulator's shelf workcell (scene 0 of the planning benchmark, problem seed 2026):
# the table, the shelf's four boards and three objects, in the robot's base frame.
# The same data as shelf.json; written by make_shelf.py. Sizes and positions in metres,
# orientations unit quaternions (x, y, z, w).
frame: panda_link0
obstacles:
- name: table
  shape: box
  size: [0.8, 1.4, 0.75]
  pose:
    position: [0.6931217488772257, 0.09120803607459321, -0.375]
    orientation: [0.0, 0.0, -0.024706958906093587, 0.9996947364979034]
- name: shelf_roof
  shape: box
  size: [0.3, 0.56, 0.02]
  pose:
    position: [0.6199867152136526, 0.004058689269346577, 0.3500000000000001]
    orientation: [0.0, 0.0, 0.0032731540411136168, 0.9999946432169641]
- name: shelf_left
  shape: box
  size: [0.3, 0.02, 0.34]
  pose:
    position: [0.6182192214995823, 0.27405290395916304, 0.17000000000000004]
    orientation: [0.0, 0.0, 0.0032731540411136168, 0.9999946432169641]
- name: shelf_right
  shape: box
  size: [0.3, 0.02, 0.34]
  pose:
    position: [0.621754208927723, -0.26593552542046994, 0.17000000000000004]
    orientation: [0.0, 0.0, 0.0032731540411136168, 0.9999946432169641]
- name: shelf_back
  shape: box
  size: [0.02, 0.56, 0.34]
  pose:
    position: [0.7599837154231871, 0.0049751674914571, 0.17000000000000004]
    orientation: [0.0, 0.0, 0.0032731540411136168, 0.9999946432169641]
- name: cup0
  shape: cylinder
  radius: 0.03
  length: 0.09
  pose:
    position: [0.6875502763685986, -0.12456050041723513, 0.04500000000000004]
    orientation: [0.0, 0.0, 0.4397121395199403, 0.898138761193835]
- name: box1
  shape: box
  size: [0.05, 0.07, 0.12]
  pose:
    position: [0.6005267486021268, 0.19072017868968696, 0.06000000000000005]
    orientation: [0.0, 0.0, 0.962014714406364, 0.27299759937706786]
- name: cube2
  shape: box
  size: [0.05, 0.05, 0.05]
  pose:
    position: [0.6337816889712429, -0.023486771011064445, 0.02499999999999991]
    orientation: [0.0, 0.0, 0.4688051345572453, 0.8833016165573134]
