"""A typed Python client of graspd (graspplan.v1 over gRPC, grpcio).

    import graspplan_client as gc

    with gc.Client("localhost:50051") as client:
        answer = client.plan(gc.paper_request())          # a graspplan.v1.PlanGraspResponse
        print(gc.pb.PlanStatus.Name(answer.status), answer.dexterity)

Calls return the contract's messages (`pb`, generated from proto/graspplan/v1/grasp_planner.proto
when the package was built) and raise `Error` (the gRPC status code and message) when graspd
answers with an error. The health protocol's messages are `health_pb`. Requests and responses are
also proto3 JSON (`from_json`, `to_json`), the files graspctl reads and prints.
"""
from __future__ import annotations

import threading
from typing import Iterable, Iterator, List, Mapping, Optional, Sequence, Tuple, Type, TypeVar, Union

import grpc
from google.protobuf import json_format
from google.protobuf.message import Message

from graspplan_client._proto import grasp_planner_pb2 as pb
from graspplan_client._proto import grasp_planner_pb2_grpc as pb_grpc
from graspplan_client._proto import health_pb2 as health_pb
from graspplan_client._proto import health_pb2_grpc as health_pb_grpc
from graspplan_client._version import __version__

__all__ = ["Client", "Error", "pb", "health_pb", "plan_request", "paper_request", "evaluate_request",
           "from_json", "to_json", "__version__"]

M = TypeVar("M", bound=Message)
#: A point (m) or direction in world: (x, y, z).
Vec3 = Sequence[float]


class Error(Exception):
    """An RPC that graspd (or the channel) ended with a status other than OK.

    `code` is the grpc.StatusCode (INVALID_ARGUMENT, UNAUTHENTICATED, DEADLINE_EXCEEDED, ...) and
    `details` graspd's message, which names the field of a rejected request
    ("contacts[0].finger: unknown finger 'ring' ..."). The grpc.RpcError is its __cause__.
    """

    def __init__(self, code: grpc.StatusCode, details: str):
        super().__init__("%s: %s" % (code.name, details))
        self.code = code
        self.details = details

    @classmethod
    def _of(cls, e: grpc.RpcError) -> "Error":
        return cls(e.code(), e.details() or "")


class Client:
    """A channel to graspd and its calls, each with a deadline.

    address: any gRPC target ("host:port", "ipv4:A:P,B:P", "dns:///name:port").
    token: sent as `authorization: Bearer <token>` on every call (graspd --auth-tokens).
    root_certificates: PEM bytes of the CA that signed graspd's certificate: the channel is then
        TLS (graspd --tls-cert/--tls-key); None: plaintext.
    timeout: the default deadline of plan, evaluate, list_hands and health, seconds.

    A context manager: leaving the `with` block closes the channel.
    """

    def __init__(self, address: str, *, token: Optional[str] = None, root_certificates: Optional[bytes] = None,
                 timeout: float = 10.0):
        if root_certificates is not None:
            self.channel = grpc.secure_channel(address, grpc.ssl_channel_credentials(root_certificates))
        else:
            self.channel = grpc.insecure_channel(address)
        self.timeout = timeout
        self._metadata: Tuple[Tuple[str, str], ...] = (("authorization", "Bearer " + token),) if token else ()
        #: The generated stub, for what the methods below do not cover.
        self.stub = pb_grpc.GraspPlannerServiceStub(self.channel)
        self._health = health_pb_grpc.HealthStub(self.channel)

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self.channel.close()

    def _call(self, method, request, timeout: Optional[float]):
        try:
            return method(request, timeout=self.timeout if timeout is None else timeout, metadata=self._metadata)
        except grpc.RpcError as e:
            raise Error._of(e) from e

    def plan(self, request: pb.PlanGraspRequest, *, timeout: Optional[float] = None) -> pb.PlanGraspResponse:
        """PlanGrasp. Expected outcomes (UNREACHABLE, LIMITS_VIOLATED, ...) are the answer's status,
        not errors; a request graspd rejects raises Error INVALID_ARGUMENT naming the field."""
        return self._call(self.stub.PlanGrasp, request, timeout)

    def evaluate(self, request: pb.EvaluateDexterityRequest, *,
                 timeout: Optional[float] = None) -> pb.EvaluateDexterityResponse:
        """EvaluateDexterity (see evaluate_request for the one of a plan's answer)."""
        return self._call(self.stub.EvaluateDexterity, request, timeout)

    def list_hands(self, *, timeout: Optional[float] = None) -> List[pb.HandInfo]:
        """ListHands: every hand graspd knows."""
        return list(self._call(self.stub.ListHands, pb.ListHandsRequest(), timeout).hands)

    def health(self, service: str = "", *, timeout: Optional[float] = None) -> str:
        """grpc.health.v1 Check of `service` ("" = the whole server): "SERVING", "NOT_SERVING", ..."""
        answer = self._call(self._health.Check, health_pb.HealthCheckRequest(service=service), timeout)
        return health_pb.HealthCheckResponse.ServingStatus.Name(answer.status)

    def stream(self, frames: Iterable[pb.PlanGraspRequest], *, lock_step: bool = False,
               timeout: Optional[float] = None) -> Iterator[pb.PlanGraspResponse]:
        """StreamPlanGrasp: the answers to `frames` (PlanGraspRequests), as they come.

        lock_step: send each frame once the previous one is answered, so that every frame is
        answered in order (a frame graspd cannot plan is answered with its `error` set). Without
        it frames go as fast as `frames` yields them and graspd answers the newest (an answer's
        skipped_frames counts those dropped before it).
        timeout: the deadline of the whole stream, seconds; None: none.
        Closing the iterator early cancels the stream; a failed stream raises Error.
        """
        answered = threading.Semaphore(0)
        done = threading.Event()

        def requests() -> Iterator[pb.PlanGraspRequest]:
            for i, frame in enumerate(frames):
                if lock_step and i > 0:
                    while not answered.acquire(timeout=0.05):
                        if done.is_set():
                            return
                if done.is_set():
                    return
                yield frame

        call = self.stub.StreamPlanGrasp(requests(), timeout=timeout, metadata=self._metadata)
        try:
            for answer in call:
                answered.release()
                yield answer
        except grpc.RpcError as e:
            raise Error._of(e) from e
        finally:
            done.set()
            call.cancel()


def plan_request(hand_id: str, contacts: Union[Mapping[str, Vec3], Iterable[Tuple[str, Vec3]]]) -> pb.PlanGraspRequest:
    """A PlanGraspRequest of a hand graspd knows and contacts (finger name → position in world, m),
    without a human hand (an arm planner's: graspd fits the palm and searches its orientation)."""
    request = pb.PlanGraspRequest()
    request.hand.hand_id = hand_id
    for finger, (x, y, z) in (contacts.items() if isinstance(contacts, Mapping) else contacts):
        request.contacts.add(finger=finger, position=pb.Vector3(x=x, y=y, z=z))
    return request


def paper_request() -> pb.PlanGraspRequest:
    """The paper's experiment on the built-in hand bh3 (tests/data/paper_sphere.request.json):
    three contacts on a 40 mm sphere's great circle, the human palm where the master-slave mapping
    starts the robot palm at the paper's start, k = 1.2."""
    request = plan_request("bh3", [("thumb", (0.0, -0.04, 0.04)), ("middle", (0.034641016151378, 0.02, 0.04)),
                                   ("index", (-0.034641016151378, 0.02, 0.04))])
    human = request.human
    human.palm_pose.position.CopyFrom(pb.Vector3(x=0.03958333333333334, y=-0.023333333333333334,
                                                 z=-0.006699999999999998))
    human.palm_pose.orientation.CopyFrom(pb.Quaternion(x=0.7071067811865476, w=0.7071067811865476))
    human.finger_length = 0.072
    human.reach = 0.0612
    request.options.scale = 1.2
    return request


def evaluate_request(answer: pb.PlanGraspResponse, hand_id: Optional[str] = None) -> pb.EvaluateDexterityRequest:
    """The EvaluateDexterityRequest of a plan's answer: its joints on its hand (answer.hand_id
    unless hand_id is given)."""
    request = pb.EvaluateDexterityRequest()
    request.hand.hand_id = hand_id or answer.hand_id
    for j in answer.joints:
        request.joints.add(name=j.name, position=j.position)
    return request


def from_json(text: Union[str, bytes], message_type: Type[M]) -> M:
    """A message from proto3 JSON, e.g. from_json(open("req.json").read(), pb.PlanGraspRequest);
    unknown fields are an error (json_format.ParseError)."""
    return json_format.Parse(text, message_type())


def to_json(message: Message) -> str:
    """proto3 JSON as graspctl prints it: the proto's field names, fields at their default included."""
    return json_format.MessageToJson(message, preserving_proto_field_name=True,
                                     including_default_value_fields=True)
