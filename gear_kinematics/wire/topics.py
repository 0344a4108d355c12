"""The node's topic names, shared by the node, the rig and the offline readers.

Recordings carry fully qualified names (``/joint_states``); readers match a topic with or
without its leading slash (:func:`same_topic`).
"""

INPUT = 'actuator/length'
#: The stamped input (input_type joint_state): sensor_msgs/JointState with actuator_ab.
INPUT_JOINT_STATE = 'actuator/joint_states'
JOINT_STATES = 'joint_states'
JOINTS = 'mechanism/joints'
MARKERS = 'mechanism/markers'
DIAGNOSTICS = '/diagnostics'
GEAR_POSITION = 'gear/position'
#: The cockpit lever (command and subscribe modes): std_msgs/String UP or DOWN.
GEAR_COMMAND = 'gear/command'
#: The transit monitor's disagree (std_msgs/Bool, latched): the position does not follow.
GEAR_DISAGREE = 'gear/disagree'
#: The reaction at each fixed joint (geometry_msgs/WrenchStamped), published with loads only.
REACTION_A = 'mechanism/reaction_A'
REACTION_C = 'mechanism/reaction_C'
REACTION_G = 'mechanism/reaction_G'
#: The reaction topics in the order of the fixed joints A, C, G.
REACTIONS = (REACTION_A, REACTION_C, REACTION_G)


def same_topic(recorded: str, name: str) -> bool:
    """Whether a recorded topic name is ``name``, leading slashes aside."""
    return recorded.lstrip('/') == name.lstrip('/')


def both_spellings(*names: str) -> list[str]:
    """Each name with and without its leading slash, for exact-match topic filters."""
    out: list[str] = []
    for name in names:
        bare = name.lstrip('/')
        out += [bare, '/' + bare]
    return out
