from fleetsight.settings import FleetSightSettings
from fleetsight.supervisor.settings import RestartPolicy
from fleetsight.supervisor.supervisor import RestartBudget, _tcp_endpoint, child_specs


def test_backoff_doubles_up_to_its_cap():
    budget = RestartBudget(RestartPolicy(max_restarts=10, backoff_initial_s=0.5, backoff_max_s=3))
    delays = [budget.next_delay(now=i, ran_for_s=0.1) for i in range(5)]
    assert delays == [0.5, 1.0, 2.0, 3.0, 3.0]


def test_a_healthy_run_resets_the_backoff():
    budget = RestartBudget(RestartPolicy(max_restarts=10, backoff_initial_s=1, healthy_after_s=5))
    assert budget.next_delay(0, 0.1) == 1
    assert budget.next_delay(1, 0.1) == 2
    assert budget.next_delay(20, 30.0) == 1


def test_budget_is_per_window():
    budget = RestartBudget(RestartPolicy(max_restarts=2, window_s=10))
    assert budget.next_delay(0, 0) is not None
    assert budget.next_delay(1, 0) is not None
    assert budget.next_delay(2, 0) is None
    assert budget.next_delay(11.5, 0) is not None


def test_child_specs_follow_the_pipeline():
    settings = FleetSightSettings(cameras=[{"id": "a"}, {"id": "b"}])
    names = [spec.name for spec in child_specs(settings, "x.yaml")]
    assert names == ["router", "camera-a", "camera-b", "detector", "pose", "tracker", "gateway"]
    router = child_specs(settings, None)[0]
    assert router.ready_endpoint == ("127.0.0.1", 7447) and "--config" not in router.argv


def test_tcp_endpoint_parsing():
    assert _tcp_endpoint(["udp/1.2.3.4:5", "tcp/[::]:7447"]) == ("::1", 7447)
    assert _tcp_endpoint(["tcp/0.0.0.0:17447"]) == ("127.0.0.1", 17447)
    assert _tcp_endpoint([]) is None
