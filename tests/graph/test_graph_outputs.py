"""Graph outputs: GraphML through networkx, and the progressive graph as a JSON channel in the episode MCAP."""

from __future__ import annotations

import json
from pathlib import Path

import networkx as nx
from mcap.reader import make_reader

from rsdata.graph.build import command_graph
from rsdata.graph.export import write
from rsdata.graph.mcap import TOPIC, write_graph_mcap
from rsdata.ingest import ingest
from rsdata.samples.frame_folder import write_frame_folder
from rsdata.validate.run import default_ontology


def test_graphml_keeps_relations_and_provenance(tmp_path: Path) -> None:
    graph = command_graph("wam hold plastic_bottle with water", default_ontology())
    g = nx.read_graphml(write(graph, tmp_path / "kg.graphml"))
    assert g.number_of_edges() == len(graph.edges)
    held = [d for _s, _t, d in g.edges(data=True) if d["relation"] == "hold"]
    assert held and held[0]["provenance"] == "predicted"


def test_the_episode_graph_grows_on_a_graph_channel_beside_the_video(tmp_path: Path) -> None:
    video = write_frame_folder(tmp_path / "raw", frames=12, width=32, height=24)
    ingest([video], tmp_path / "ds")
    episode = video.name
    n = write_graph_mcap(tmp_path / "ds", episode, default_ontology(), tmp_path / "kg.mcap")
    assert n == 3  # one state per command segment
    with (tmp_path / "kg.mcap").open("rb") as handle:
        reader = make_reader(handle)
        states = [(m.log_time, json.loads(m.data)) for _s, _c, m in reader.iter_messages(topics=[TOPIC])]
        topics = {c.topic for c in reader.get_summary().channels.values()}
    assert len(states) == 3 and {"/color/image", "/depth/image", TOPIC} <= topics
    sizes = [len(s["edges"]) for _t, s in states]
    assert sizes == sorted(sizes) and sizes[0] < sizes[-1]  # the graph only grows
    assert [t for t, _s in states] == sorted(t for t, _s in states)
