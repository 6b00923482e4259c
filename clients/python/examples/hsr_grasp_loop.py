"""The loop an HSR grasping controller runs with suitgraph.

detect -> select -> execute -> report, for every object the robot is asked
to grasp. The robot parts are stubbed by ``execute_grasp_on_robot`` and
``detect_object``: replace them with your perception and your execution
model's policy (for example a ROS action client).

    python examples/hsr_grasp_loop.py --url http://127.0.0.1:8080 --objects Orange Banana
"""

import argparse
import random
import sys

from suitgraph_client import Client, Model, ProblemError, TransportError


def detect_object(requested: str) -> str:
    """STUB: the robot's perception. Returns the detected object's class name."""
    return requested


def execute_grasp_on_robot(model: Model, object_class: str) -> bool:
    """STUB: execute the model's policy on the robot and judge the outcome.

    A real controller samples grasp parameters from ``model.parameters`` (or
    loads the model from ``model.uri``), executes the grasp and checks that
    the object is still in the gripper after retracting the arm.
    """
    print(f"  executing model '{model.name}' (learned for {model.object_class.name}) on {object_class}")
    return random.random() < 0.7


def grasp(client: Client, object_class: str, robot_id: str) -> None:
    detected = detect_object(object_class)
    selection = client.select("grasp", detected, robot_id=robot_id)
    print(f"  {selection.explanation}")
    model = selection.model
    if selection.next_step == "learn" or model is None:
        print(f"  no model fits {detected}: learn a new one ({selection.new_model_reason})")
        return
    print(f"  decision {selection.decision}: model {model.name}")
    success = execute_grasp_on_robot(model, detected)
    outcome = client.report(selection, success, details={"robot": robot_id})
    pair = outcome.pair
    lo, hi = pair.interval
    print(f"  reported {'success' if success else 'failure'}: "
          f"{pair.successes}/{pair.successes + pair.failures} so far, "
          f"posterior mean {pair.mean:.2f} (90% interval {lo:.2f}-{hi:.2f})")
    if selection.next_step == "execute_and_learn":
        print(f"  no model is suitable enough for {detected} ({selection.new_model_reason}): learn one too")


def main() -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--url", default="http://127.0.0.1:8080")
    parser.add_argument("--token", default=None)
    parser.add_argument("--robot-id", default="hsr-1")
    parser.add_argument("--objects", nargs="+", default=["Orange", "Banana", "Baseball"])
    args = parser.parse_args()
    with Client(args.url, token=args.token, timeout=5.0) as client:
        for obj in args.objects:
            print(f"grasp {obj}")
            try:
                grasp(client, obj, args.robot_id)
            except ProblemError as e:
                print(f"  the service refused: {e.status} {e.title}: {e.detail}")
            except TransportError as e:
                print(f"  the service is unreachable: {e}")
                return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
