"""What `ease track --record` draws: the agent's view with alpha as heat and u_t as a circle, and the whole scene
with the view rectangle and the target's box (track/overlay.py, PanCropEnv.overview)."""

import numpy as np

from ease_cli.track.overlay import agent_view

SIDE = 336


def test_the_agent_view_shows_alpha_where_it_is_and_u_t_as_a_circle():
    obs = np.full((84, 84, 3), 128, np.uint8)  # a flat grey view: whatever differs was drawn
    alpha = np.zeros((7, 7))
    alpha[3, 5] = 1.0  # all the uncertainty in the cell right of the centre
    plain = agent_view(obs, None, None, SIDE)
    img = agent_view(obs, alpha, (0.5, 0.0), SIDE)
    cell = SIDE // 7
    hot = img[3 * cell + cell // 2, 5 * cell + cell // 2].astype(int)
    cold = img[cell // 2, cell // 2].astype(int)
    assert np.abs(hot - cold).sum() > 60  # the heat lies on the uncertain cell
    assert (img[6 * cell + cell // 2, cell // 2].astype(int) == cold).all()  # cells without alpha all look alike
    # u_t = (0.5, 0): a blue circle (BGR 255, 80, 0) of radius side / 14 around x = 0.75 side, y = side / 2
    cx, cy, r = int(0.75 * SIDE), SIDE // 2, SIDE // 14
    ring = [img[cy, cx + r], img[cy, cx - r], img[cy + r, cx], img[cy - r, cx]]
    assert all(p[0] > 200 and p[2] < 80 for p in ring), ring
    assert not (img[cy, cx] == ring[0]).all()  # a ring, not a disc
    # the centre c_t as a white cross
    assert (img[SIDE // 2, SIDE // 2 - 6] == 255).all() and (img[SIDE // 2 - 6, SIDE // 2] == 255).all()
    # no alpha and no u_t: the view and the cross only
    assert (plain[10, 10] == 128).all()


def test_the_overview_draws_the_view_rectangle_and_the_target_box():
    from ease_cli.track.recording import make_env

    env = make_env("ease/Room-L0-v0", 84)
    env.reset(seed=3)
    img = env.overview(width=480)
    s = 480 / env.layout.width
    side = env.view_side / env.zoom
    x0, y0 = (env.cam - side / 2) * s
    edge = img[int(y0), int(x0) + 2:int(x0 + side * s) - 2]  # the rectangle's top edge, RGB
    assert (edge == (255, 255, 0)).all(axis=1).mean() > 0.9, edge[:5]
    box_colour = (img == (255, 0, 0)).all(axis=2)  # the target's box (BGR red, shown RGB)
    assert box_colour.sum() > 20
    ys, xs = np.nonzero(box_colour)
    tx, ty = env.actors[0].x * s, env.actors[0].y * s  # the target stands inside its box
    assert xs.min() <= tx <= xs.max() and ys.min() <= ty <= ys.max() + 2
    env.close()
