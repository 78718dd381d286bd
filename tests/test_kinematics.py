import numpy as np

from helpers import random_local_rotations
from core import kinematics as kin
from core import rotations as rot
from core.skeleton import (JOINT_INDEX, KEY_BONE_NAMES, MIRROR, NUM_JOINTS, PARENTS, bone_lengths,
                           bone_tails, key_bone_lengths)


def test_parents_precede_children():
    assert PARENTS[0] == -1
    assert all(0 <= PARENTS[j] < j for j in range(1, NUM_JOINTS))
    assert np.array_equal(MIRROR[MIRROR], np.arange(NUM_JOINTS))
    assert MIRROR[JOINT_INDEX["left_wrist"]] == JOINT_INDEX["right_wrist"]


def test_fk_hand_built_three_joint_chain():
    parents = np.array([-1, 0, 1])
    rest = np.array([[0.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0]])
    Rz90 = rot.axis_rotation(2, np.pi / 2)
    local = np.stack([Rz90, Rz90, np.eye(3)])
    G, J = kin.forward_kinematics(local, rest, trans=np.array([0.0, 0.0, 5.0]), parents=parents)
    # Root turns the chain to +Y, the second joint turns it on to -X.
    np.testing.assert_allclose(J, [[0, 0, 5], [0, 1, 5], [-1, 1, 5]], atol=1e-12)
    np.testing.assert_allclose(G[2], Rz90 @ Rz90, atol=1e-12)


def test_fk_matches_hand_built_arm_chain(template, rng):
    local = random_local_rotations(rng, 4)
    trans = rng.normal(size=(4, 3))
    G, J = kin.forward_kinematics(local, template.rest_joints, trans)
    rest = template.rest_joints
    chain = ["pelvis", "spine1", "spine2", "spine3", "left_collar", "left_shoulder", "left_elbow", "left_wrist"]
    for f in range(4):
        R_acc = np.eye(3)
        pos = rest[0] + trans[f]
        for a, b in zip(chain[:-1], chain[1:]):
            R_acc = R_acc @ local[f, JOINT_INDEX[a]]
            pos = pos + R_acc @ (rest[JOINT_INDEX[b]] - rest[JOINT_INDEX[a]])
            np.testing.assert_allclose(J[f, JOINT_INDEX[b]], pos, atol=1e-12)


def test_fk_by_pointer_doubling_matches_level_by_level(template, rng):
    """A few poses go through the pointer-doubling path, more through the levels; same numbers,
    with a per-pose rest skeleton and a translation too."""
    from core.skeleton import pointer_jumps
    assert len(pointer_jumps()) == 4                   # chains of up to 9 joints: 2^4 >= 9
    assert [len(t) for t in pointer_jumps(np.array([-1, 0, 1]))] == [4, 4]
    levels = PARENTS.copy()                            # not PARENTS itself: the level-by-level path
    for shape in [(), (3,), (2, 2)]:
        local = random_local_rotations(rng, int(np.prod(shape)), max_angle=1.5).reshape(shape + (NUM_JOINTS, 3, 3))
        trans = rng.normal(size=shape + (3,))
        rest = template.rest_joints * rng.uniform(0.9, 1.1, size=shape + (1, 1))
        G, J = kin.forward_kinematics(local, rest, trans)
        G_ref, J_ref = kin.forward_kinematics(local, rest, trans, parents=levels)
        np.testing.assert_allclose(G, G_ref, atol=1e-12)
        np.testing.assert_allclose(J, J_ref, atol=1e-12)


def test_fk_identity_is_rest_and_keeps_bone_lengths(template, rng):
    rest = template.rest_joints
    G, J = kin.forward_kinematics(np.tile(np.eye(3), (NUM_JOINTS, 1, 1)), rest)
    np.testing.assert_allclose(J, rest, atol=1e-12)
    G, J = kin.forward_kinematics(random_local_rotations(rng, 10), rest)
    np.testing.assert_allclose(bone_lengths(J), np.broadcast_to(bone_lengths(rest), (10, NUM_JOINTS)), atol=1e-12)
    np.testing.assert_allclose(key_bone_lengths(J), np.broadcast_to(key_bone_lengths(rest), (10, 7)), atol=1e-12)


def test_global_to_local_inverts_fk(template, rng):
    local = random_local_rotations(rng, 6)
    G, _ = kin.forward_kinematics(local, template.rest_joints)
    np.testing.assert_allclose(kin.global_to_local(G), local, atol=1e-12)


def test_lbs_rest_and_rigid_motion(template, rng):
    ident = np.tile(np.eye(3), (NUM_JOINTS, 1, 1))
    G, J = kin.forward_kinematics(ident, template.rest_joints)
    np.testing.assert_allclose(kin.linear_blend_skinning(template.vertices, template.weights, G, J,
                                                         template.rest_joints), template.vertices, atol=1e-12)
    # Turning only the root moves the whole body rigidly about the pelvis.
    R = rot.axis_angle_to_matrix(np.array([0.2, -1.0, 0.4]))
    local = ident.copy()
    local[0] = R
    t = np.array([0.5, 0.1, 3.0])
    V = template.pose_mesh(local[None], t[None])[0]
    p0 = template.rest_joints[0]
    np.testing.assert_allclose(V, (template.vertices - p0) @ R.T + p0 + t, atol=1e-10)


def test_lbs_single_bone_vertices_follow_the_bone(template, rng):
    local = random_local_rotations(rng, 2)
    G, J = kin.forward_kinematics(local, template.rest_joints)
    V = kin.linear_blend_skinning(template.vertices, template.weights, G, J, template.rest_joints)
    j = JOINT_INDEX["left_elbow"]
    rigid = np.flatnonzero(template.weights[:, j] > 1 - 1e-6)
    assert len(rigid) > 50
    expected = np.einsum("fab,vb->fva", G[:, j], template.vertices[rigid] - template.rest_joints[j]) + J[:, None, j]
    np.testing.assert_allclose(V[:, rigid], expected, atol=1e-9)


def test_key_bone_lengths_by_hand(template):
    rest = template.rest_joints
    kb = dict(zip(KEY_BONE_NAMES, key_bone_lengths(rest)))
    d = lambda a, b: np.linalg.norm(rest[JOINT_INDEX[a]] - rest[JOINT_INDEX[b]])  # noqa: E731
    np.testing.assert_allclose(kb["upper_arm"], 0.5 * (d("left_shoulder", "left_elbow") + d("right_shoulder", "right_elbow")))
    np.testing.assert_allclose(kb["lower_leg"], 0.5 * (d("left_knee", "left_ankle") + d("right_knee", "right_ankle")))
    np.testing.assert_allclose(kb["spine"], d("pelvis", "spine1") + d("spine1", "spine2") + d("spine2", "spine3") + d("spine3", "neck"))
    # Human ranges for a 1.67 m adult.
    assert 0.2 < kb["upper_arm"] < 0.35 and 0.35 < kb["upper_leg"] < 0.5 and 0.4 < kb["spine"] < 0.65


def test_attached_points_move_rigidly(template, rng):
    sites = template.imu_sites()
    local = random_local_rotations(rng, 3)
    G, J = kin.forward_kinematics(local, template.rest_joints)
    P = sites.positions(G, J)
    for n, b in enumerate(sites.bones):
        np.testing.assert_allclose(np.linalg.norm(P[:, n] - J[:, b], axis=-1), np.linalg.norm(sites.offsets[n]), atol=1e-12)
    np.testing.assert_allclose(sites.orientations(G), G[:, sites.bones])


def test_bone_tails_point_at_children(template):
    tails = bone_tails(template.rest_joints)
    np.testing.assert_allclose(tails[JOINT_INDEX["left_shoulder"]], template.rest_joints[JOINT_INDEX["left_elbow"]])
    assert tails[JOINT_INDEX["head"]][1] > template.rest_joints[JOINT_INDEX["head"]][1]
    assert np.all(np.linalg.norm(tails - template.rest_joints, axis=-1) > 0.01)
