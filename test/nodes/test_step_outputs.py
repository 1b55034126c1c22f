"""Unit test of nodes/common.StepOutputs: the lockstep republish cascade's memory."""

from quadftc_ros.nodes.common import StepOutputs


class _Publisher:
    def __init__(self) -> None:
        self.sent: list = []

    def publish(self, msg) -> None:
        self.sent.append(msg)


def test_a_duplicate_of_the_last_computed_step_resends_its_outputs_in_lockstep_only():
    outputs, pub_a, pub_b = StepOutputs(), _Publisher(), _Publisher()
    assert not outputs.pass_on_duplicate(0, lockstep=True)  # nothing computed yet
    outputs.begin(7)
    outputs.publish(pub_a, 'trim(7)')
    outputs.publish(pub_a, 'out(8)')
    outputs.publish(pub_b, 'wrench(7)')
    assert not outputs.pass_on_duplicate(8, lockstep=True)  # a new step: compute it
    assert not outputs.pass_on_duplicate(7, lockstep=False)  # realtime: never
    assert pub_a.sent == ['trim(7)', 'out(8)'] and pub_b.sent == ['wrench(7)']
    assert outputs.pass_on_duplicate(7, lockstep=True)
    assert pub_a.sent == ['trim(7)', 'out(8)'] * 2 and pub_b.sent == ['wrench(7)'] * 2
    outputs.clear()
    assert not outputs.pass_on_duplicate(7, lockstep=True)
