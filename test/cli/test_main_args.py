"""``manip-plan`` argument handling: negative joint angles after an option."""

from manip_planner.cli.main import _attach_negative_values, build_parser


def test_negative_values_are_attached_to_their_option():
    argv = ["plan", "--start", "-1.2,0.3,-0.001", "--goal", "-.5,0.2,0.6", "--json", "--duration", "2"]
    fixed = _attach_negative_values(argv)
    assert fixed == ["plan", "--start=-1.2,0.3,-0.001", "--goal=-.5,0.2,0.6", "--json", "--duration", "2"]
    args = build_parser().parse_args(fixed)
    assert args.start == "-1.2,0.3,-0.001" and args.goal == "-.5,0.2,0.6"


def test_options_are_not_swallowed():
    assert _attach_negative_values(["plan", "--json", "--no-singularity"]) == ["plan", "--json", "--no-singularity"]
