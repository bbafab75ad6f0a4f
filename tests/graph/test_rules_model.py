"""The offline rules model: plain English (and similar wordings) into the agents' tool calls."""

from __future__ import annotations

import json

import pytest
from dialogue_runner import matches
from langchain_core.messages import AIMessage, HumanMessage, SystemMessage, ToolMessage

from chatstitch.graph.rules_model import (
    RulesChatModel,
    explicit_ids,
    metric_distances,
    plain_text,
    specialist_call,
)
from chatstitch.tools.agent_tasks import planner_tools

FILES = [
    {"id": "street", "kind": "rig", "label": "bundled sample rig 'street'"},
    {"id": "street-partners", "kind": "partners", "label": "bundled sample partners of 'street'"},
]
TWO = [
    {"id": "7", "category": "suv", "color": "red"},
    {"id": "12", "category": "van", "color": "black"},
]

THREE = [  # two trucks
    {"id": "3", "category": "truck", "color": "silver"},
    {"id": "5", "category": "truck", "color": "black"},
    {"id": "7", "category": "suv", "color": "red"},
    {"id": "2", "category": "van", "color": "green"},
    {"id": "4", "category": "hatchback", "color": "white"},
]

SILVER = [
    {"id": "2", "category": "truck", "color": "silver"},
    {"id": "3", "category": "hatchback", "color": "silver"},
]

# the sample street's layout: ahead (x) and left (y) of the ego, in metres
PLACED = [
    {"id": "2", "category": "van", "color": "green", "ego_xy": [18, 0.1]},
    {"id": "3", "category": "hatchback", "color": "silver", "ego_xy": [19.4, 3.5]},
    {"id": "4", "category": "truck", "color": "black", "ego_xy": [6.4, -3.5]},
    {"id": "5", "category": "suv", "color": "silver", "ego_xy": [-40, -8]},
    {"id": "6", "category": "truck", "color": "silver", "ego_xy": [-18, 0]},
]

# the scene after "make car 3 green": what a correction corrects
AFTER_PAINTING_3 = {
    "partners": THREE,
    "last_tasks": [{"agent": "asset_management", "instruction": "Paint partner 3 green.", "partner_id": "3"}],
}
AFTER_PAINTING_3_AND_7 = {
    "partners": THREE,
    "last_tasks": [
        {"agent": "asset_management", "instruction": "Paint partner 3 green.", "partner_id": "3"},
        {"agent": "asset_management", "instruction": "Paint partner 7 green.", "partner_id": "7"},
    ],
}


def _context(
    partners=(),
    focus=None,
    stitched=True,
    last_tasks=(),
    hidden=None,
    video=False,
    last_change_correctable=None,
    asked_about=(),
    last_change=None,
    last_step=None,
) -> str:
    data = {
        "scene": {
            "rig": {"id": "street"} if stitched else None,
            "stitched": stitched,
            "focus": focus,
            "partners": list(partners),
        },
        "files": FILES,
        "capabilities": {"renderer": True, "video": video},
        "hidden": hidden or {"ids": [], "definition": "none"},
        "last_tasks": list(last_tasks),
    }
    if last_change_correctable is not None:
        data["last_change_correctable"] = last_change_correctable
    if asked_about:
        data["asked_about"] = list(asked_about)
    if last_change is not None:
        data["last_change"] = last_change
    if last_step is not None:
        data["last_step"] = last_step
    return "<context>\n" + json.dumps(data) + "\n</context>"


def plan(text, **context):
    model = RulesChatModel().bind_tools(planner_tools())
    message = model.invoke([SystemMessage("prompt\n" + _context(**context)), HumanMessage(text)])
    assert len(message.tool_calls) == 1, message
    return message.tool_calls[0]["name"], message.tool_calls[0]["args"]


PLANS = [
    (
        "Stitch the surround view from the sample street",
        {},
        "plan_tasks",
        {"tasks": [{"agent": "background_stitching", "instruction": "~rig 'street'"}]},
    ),
    (
        "please stitch samples/street/rig.json with homography",
        {},
        "plan_tasks",
        {"tasks": [{"agent": "background_stitching", "instruction": "~method homography"}]},
    ),
    (
        "car 7 is a red SUV at 39.9571 N 116.3107 E, heading 90",
        {},
        "plan_tasks",
        {
            "tasks": [
                {
                    "agent": "relative_pose",
                    "partner_id": "7",
                    "instruction": "~GPS 39.9571, 116.3107 with heading 90",
                },
                {"agent": "perspective"},
                {"agent": "asset_management", "instruction": "~'red SUV'"},
            ]
        },
    ),
    (
        "vehicle #4 is a truck located at 33.8688 S, 151.2093 E",
        {},
        "plan_tasks",
        {"tasks": [{"agent": "relative_pose", "instruction": "~GPS -33.8688, 151.2093"}, {}, {}]},
    ),
    (
        "Partner car 7 is a red SUV at 39.95712, 116.31071, heading 92 degrees, 4.7 m long",
        {},
        "plan_tasks",
        {"tasks": [{}, {"agent": "perspective", "instruction": "~length 4.7 m"}, {}]},
    ),
    (
        "there is a blue van 12 m behind us and 3 m to the right",
        {"partners": TWO},
        "plan_tasks",
        {
            "tasks": [
                {
                    "agent": "relative_pose",
                    "partner_id": "13",
                    "instruction": "~12 m behind and 3 m to the right",
                },
                {},
                {"agent": "asset_management", "instruction": "~'blue van'"},
            ]
        },
    ),
    (
        "read the partners from the sample",
        {},
        "plan_tasks",
        {"tasks": [{"agent": "relative_pose", "instruction": "~'street-partners'"}]},
    ),
    (
        "paint it green",
        {"partners": TWO, "focus": "12"},
        "plan_tasks",
        {"tasks": [{"agent": "asset_management", "partner_id": "12", "instruction": "~green"}]},
    ),
    (
        "colour car 7 #ff8800",
        {"partners": TWO},
        "plan_tasks",
        {"tasks": [{"agent": "asset_management", "partner_id": "7", "instruction": "~#ff8800"}]},
    ),
    (
        "make the red one white",
        {"partners": TWO},
        "plan_tasks",
        {"tasks": [{"agent": "asset_management", "partner_id": "7", "instruction": "~white"}]},
    ),
    ("make it green", {"partners": TWO}, "ask_user", {"options": ["car 7 (red suv)", "car 12 (black van)"]}),
    ("make it green", {"partners": TWO[:1]}, "plan_tasks", {"tasks": [{"partner_id": "7"}]}),
    (
        "delete partner 12",
        {"partners": TWO},
        "plan_tasks",
        {"tasks": [{"agent": "relative_pose", "instruction": "Remove partner 12."}]},
    ),
    (
        "show car 12 through the wall",
        {"partners": TWO},
        "plan_tasks",
        {"tasks": [{"agent": "view_change", "partner_id": "12"}, {"agent": "foreground_rendering"}]},
    ),
    (
        "x-ray the van",
        {"partners": TWO},
        "plan_tasks",
        {"tasks": [{"partner_id": "12"}, {"partner_id": "12"}]},
    ),
    (
        "much more transparent",
        {"partners": TWO, "focus": "7"},
        "plan_tasks",
        {"tasks": [{"instruction": "Make partner 7 more transparent by 0.3."}]},
    ),
    (
        "less transparent please",
        {"partners": TWO, "focus": "7"},
        "plan_tasks",
        {"tasks": [{"instruction": "Make partner 7 more opaque by 0.2."}]},
    ),
    (  # a degree of transparency: no second request to show a partner already shown through
        "make car 7 more see-through",
        {"partners": [{**TWO[0], "see_through": True}, TWO[1]]},
        "plan_tasks",
        {"tasks": [{"instruction": "Make partner 7 more transparent by 0.2."}]},
    ),
    (
        "make car 7 more see-through",
        {"partners": TWO},
        "plan_tasks",
        {
            "tasks": [
                {"agent": "view_change", "partner_id": "7"},
                {"agent": "foreground_rendering", "instruction": "Show partner 7 through occluders."},
                {"agent": "foreground_rendering", "instruction": "Make partner 7 more transparent by 0.2."},
            ]
        },
    ),
    (  # "a bit" is a degree, not a model called "bit more see through"
        "make it a bit more see through",
        {"partners": [{**TWO[0], "see_through": True}, TWO[1]], "focus": "7"},
        "plan_tasks",
        {"tasks": [{"instruction": "Make partner 7 more transparent by 0.1."}]},
    ),
    (  # a negation turns see-through off, it does not turn it on
        "stop showing car 7 through walls",
        {"partners": [{**TWO[0], "see_through": True}, TWO[1]]},
        "plan_tasks",
        {"tasks": [{"agent": "foreground_rendering", "instruction": "~Stop showing partner 7 through"}]},
    ),
    (
        "don't show car 12 through the buildings any more",
        {"partners": TWO},
        "plan_tasks",
        {"tasks": [{"instruction": "Stop showing partner 12 through occluders."}]},
    ),
    (  # "all" means every partner, not the one in focus
        "remove all partners",
        {"partners": TWO, "focus": "12"},
        "plan_tasks",
        {"tasks": [{"instruction": "Remove partner 7."}, {"instruction": "Remove partner 12."}]},
    ),
    (
        "use a bus for car 12",
        {"partners": TWO},
        "plan_tasks",
        {"tasks": [{"agent": "asset_management", "partner_id": "12", "instruction": "~'bus'"}]},
    ),
    (
        "what partners are there?",
        {"partners": TWO, "hidden": {"ids": ["12"], "definition": "x"}},
        "reply",
        {"text": "2 partners: car 7 (red suv); car 12 (black van, behind a building)."},
    ),
    (
        "which cars are hidden?",
        {"partners": TWO, "hidden": {"ids": ["12"], "definition": "x"}},
        "reply",
        {"text": "1 partner behind a building: car 12 (black van)."},
    ),
    ("how many cars are there", {}, "reply", {"text": "~no partners yet"}),
    (  # a partner stated by its offset, as by GPS
        "car 9 is a blue bus 15 m behind us",
        {},
        "plan_tasks",
        {
            "tasks": [
                {
                    "partner_id": "9",
                    "instruction": "Place partner 9 (bus, blue) 15 m behind and 0 m to the left of the ego.",
                },
                {"agent": "perspective"},
                {"agent": "asset_management", "instruction": "~'blue bus'"},
            ]
        },
    ),
    # ids, as people write them: lists, ranges, words; each named partner, never the focused one
    (
        "remove cars 3 and 5",
        {"partners": THREE, "focus": "7"},
        "plan_tasks",
        {"tasks": [{"instruction": "Remove partner 3."}, {"instruction": "Remove partner 5."}]},
    ),
    ("remove car two", {"partners": THREE, "focus": "7"}, "plan_tasks", {"tasks": [{"partner_id": "2"}]}),
    (
        "color cars 3 through 5 yellow",
        {"partners": THREE},
        "plan_tasks",
        {"tasks": [{"partner_id": "3"}, {"partner_id": "4"}, {"partner_id": "5"}]},
    ),
    (  # each partner its own colour
        "make car 3 red and car 5 blue",
        {"partners": THREE},
        "plan_tasks",
        {"tasks": [{"instruction": "Paint partner 3 red."}, {"instruction": "Paint partner 5 blue."}]},
    ),
    (
        "make cars 3 and 5 red",
        {"partners": THREE},
        "plan_tasks",
        {"tasks": [{"instruction": "Paint partner 3 red."}, {"instruction": "Paint partner 5 red."}]},
    ),
    (  # a plural description: every partner it fits
        "make the trucks white",
        {"partners": THREE, "focus": "7"},
        "plan_tasks",
        {"tasks": [{"partner_id": "3"}, {"partner_id": "5"}]},
    ),
    (
        "show me the hidden car",
        {"partners": THREE, "focus": "7", "hidden": {"ids": ["5"], "definition": "x"}},
        "plan_tasks",
        {"tasks": [{"agent": "view_change", "partner_id": "5"}, {"agent": "foreground_rendering"}]},
    ),
    ("make the first car red", {"partners": THREE, "focus": "7"}, "ask_user", {"question": "~Which partner"}),
    (  # a colour beside a model is a paint job too
        "make car 3 blue and use the bus model",
        {"partners": THREE},
        "plan_tasks",
        {"tasks": [{"instruction": "Paint partner 3 blue."}, {"instruction": "~'bus' model"}]},
    ),
    (
        "make car 7 50% transparent",
        {"partners": TWO},
        "plan_tasks",
        {"tasks": [{"instruction": "Set the opacity of partner 7 to 0.5."}]},
    ),
    (
        "car 12 at 30 percent opacity",
        {"partners": TWO},
        "plan_tasks",
        {"tasks": [{"instruction": "Set the opacity of partner 12 to 0.3."}]},
    ),
    (
        "make it fully opaque",
        {"partners": TWO, "focus": "7"},
        "plan_tasks",
        {"tasks": [{"instruction": "Set the opacity of partner 7 to 1."}]},
    ),
    (
        "give car 7 the jeep model",
        {"partners": TWO},
        "plan_tasks",
        {"tasks": [{"agent": "asset_management", "instruction": "~'jeep'"}]},
    ),
    (
        "change car 12's model to a bus",
        {"partners": TWO},
        "plan_tasks",
        {"tasks": [{"partner_id": "12", "instruction": "~'bus'"}]},
    ),
    (
        "car 7 should look like a pickup",
        {"partners": TWO},
        "plan_tasks",
        {"tasks": [{"instruction": "~'pickup'"}]},
    ),
    ("undo everything", {}, "undo", {"steps": 50}),
    ("redo twice", {}, "redo", {"steps": 2}),
    ("take that back", {}, "undo", {"steps": 1}),
    (
        "is car 12 hidden?",
        {"partners": TWO, "hidden": {"ids": ["12"], "definition": "x"}},
        "reply",
        {"text": "Car 12 (black van) is hidden behind a building."},
    ),
    (
        "where is car 7?",
        {"partners": [{**TWO[0], "ego_xy": [12.4, -3.2], "visible": True}]},
        "reply",
        {"text": "Car 7 (red suv) is 12 m ahead and 3 m to the right, in view, not counted as hidden."},
    ),
    (  # other layouts of a GPS definition keep the type, colour and heading
        "car 7: black bus, 39.95715, 116.31090, heading 270 deg",
        {},
        "plan_tasks",
        {
            "tasks": [
                {"instruction": "~partner 7 (bus, black) at GPS 39.95715, 116.3109 with heading 270 degrees"},
                {},
                {},
            ]
        },
    ),
    (
        "there is a partner, car 9, a green van at (39.95705, 116.31075) facing east",
        {},
        "plan_tasks",
        {"tasks": [{"instruction": "~(van, green) at GPS 39.95705, 116.31075 with heading 90"}, {}, {}]},
    ),
    (
        "spawn a green hatchback 12 m ahead",
        {},
        "plan_tasks",
        {"tasks": [{"instruction": "~(hatchback, green) 12 m ahead"}, {}, {}]},
    ),
    (
        "let me see the hidden partners",
        {"partners": THREE, "hidden": {"ids": ["5"], "definition": "x"}},
        "plan_tasks",
        {"tasks": [{"agent": "view_change", "partner_id": "5"}, {"agent": "foreground_rendering"}]},
    ),
    (  # "them" after a change of several partners: those partners
        "make them both yellow",
        {
            "partners": THREE,
            "focus": "7",
            "last_tasks": [
                {
                    "agent": "foreground_rendering",
                    "instruction": "Show partner 3 through occluders.",
                    "partner_id": "3",
                },
                {
                    "agent": "foreground_rendering",
                    "instruction": "Show partner 5 through occluders.",
                    "partner_id": "5",
                },
            ],
        },
        "plan_tasks",
        {"tasks": [{"instruction": "Paint partner 3 yellow."}, {"instruction": "Paint partner 5 yellow."}]},
    ),
    (
        "car 3 red please",
        {"partners": THREE},
        "plan_tasks",
        {"tasks": [{"instruction": "Paint partner 3 red."}]},
    ),
    (  # "except" keeps the partners it names
        "remove all partners except car 7",
        {"partners": TWO},
        "plan_tasks",
        {"tasks": [{"instruction": "Remove partner 12."}]},
    ),
    (
        "make every car red except car 3",
        {"partners": THREE},
        "plan_tasks",
        {"tasks": [{"partner_id": "5"}, {"partner_id": "7"}, {"partner_id": "2"}, {"partner_id": "4"}]},
    ),
    (  # removing a property is no removal of the partner
        "remove the transparency from car 7",
        {"partners": TWO},
        "reply",
        {"text": "~did not understand"},
    ),
    ("never mind, forget it", {"partners": TWO, "focus": "7"}, "reply", {"text": "~nothing was changed"}),
    (  # a targeted undo is explained, not guessed from the digit in it
        "undo the colour change on car 3",
        {"partners": THREE},
        "reply",
        {"text": "~newest first"},
    ),
    ("oops, undo that", {}, "undo", {"steps": 1}),
    ("can you redo that?", {}, "redo", {"steps": 1}),
    (
        "redo the stitching with the homography method",
        {},
        "plan_tasks",
        {"tasks": [{"agent": "background_stitching", "instruction": "~method homography"}]},
    ),
    (  # a percentage is no partner id
        "set car 4 to 10 percent opacity",
        {"partners": THREE},
        "plan_tasks",
        {"tasks": [{"instruction": "Set the opacity of partner 4 to 0.1."}]},
    ),
    (
        "turn off see-through for car 7",
        {"partners": [{**TWO[0], "see_through": True}, TWO[1]]},
        "plan_tasks",
        {"tasks": [{"instruction": "Stop showing partner 7 through occluders."}]},
    ),
    (  # a colour is no model
        "make it a dark green",
        {"partners": TWO, "focus": "7"},
        "plan_tasks",
        {"tasks": [{"instruction": "Paint partner 7 dark green."}]},
    ),
    (
        "make it a tiny bit more transparent",
        {"partners": TWO, "focus": "7"},
        "plan_tasks",
        {"tasks": [{"instruction": "Make partner 7 more transparent by 0.1."}]},
    ),
    (
        "add a red bus at 39.95715, 116.31090 heading 270",
        {},
        "plan_tasks",
        {"tasks": [{"instruction": "~(bus, red) at GPS 39.95715, 116.3109 with heading 270"}, {}, {}]},
    ),
    (
        "put the milk truck model on car 12",
        {"partners": TWO},
        "plan_tasks",
        {"tasks": [{"partner_id": "12"}]},
    ),
    (
        "switch car 12 to the jeep model",
        {"partners": TWO},
        "plan_tasks",
        {"tasks": [{"instruction": "~'jeep'"}]},
    ),
    ("car 7 should be a bus", {"partners": TWO}, "plan_tasks", {"tasks": [{"instruction": "~'bus'"}]}),
    (  # clauses: each its own action and partner
        "make car 7 red and car 12 more transparent",
        {"partners": TWO},
        "plan_tasks",
        {
            "tasks": [
                {"instruction": "Paint partner 7 red."},
                {"instruction": "Make partner 12 more transparent by 0.2."},
            ]
        },
    ),
    (
        "remove car 7 and make car 12 blue",
        {"partners": TWO},
        "plan_tasks",
        {"tasks": [{"instruction": "Remove partner 7."}, {"instruction": "Paint partner 12 blue."}]},
    ),
    (
        "show car 7 through the building and make it blue",
        {"partners": TWO, "focus": "12"},
        "plan_tasks",
        {
            "tasks": [
                {"agent": "view_change", "partner_id": "7"},
                {"agent": "foreground_rendering", "partner_id": "7"},
                {"instruction": "Paint partner 7 blue."},
            ]
        },
    ),
    (
        "add a sedan 30 m ahead and paint it blue",
        {"partners": TWO},
        "plan_tasks",
        {
            "tasks": [
                {"partner_id": "13"},
                {"partner_id": "13"},
                {},
                {"instruction": "Paint partner 13 blue."},
            ]
        },
    ),
    (
        "make car 7 red and dance a jig",
        {"partners": TWO},
        "plan_tasks",
        {"tasks": [{"instruction": "Paint partner 7 red."}]},
    ),
    (  # placing relative to another partner is not supported: said, not guessed
        "place a red sedan 10 m to the right of car 3",
        {"partners": THREE},
        "reply",
        {"text": "~relative to our car"},
    ),
    (
        "are any partners hidden?",
        {"partners": THREE, "hidden": {"ids": ["5"], "definition": "x"}},
        "reply",
        {"text": "1 partner behind a building: car 5 (black truck)."},
    ),
    (  # the colour that picks the partner is no paint job
        "make the black truck 50 percent transparent",
        {"partners": THREE},
        "plan_tasks",
        {"tasks": [{"instruction": "Set the opacity of partner 5 to 0.5."}]},
    ),
    (
        "make the first truck red",
        {"partners": THREE, "focus": "7"},
        "ask_user",
        {"question": "~Which partner"},
    ),
    (
        "make the black truck a bus",
        {"partners": THREE},
        "plan_tasks",
        {"tasks": [{"partner_id": "5", "instruction": "~'bus'"}]},
    ),
    (
        "increase the transparency of car 7",
        {"partners": TWO},
        "plan_tasks",
        {"tasks": [{"instruction": "Make partner 7 more transparent by 0.2."}]},
    ),
    (
        "raise car 12's opacity a bit",
        {"partners": TWO},
        "plan_tasks",
        {"tasks": [{"instruction": "Make partner 12 more opaque by 0.1."}]},
    ),
    (
        "insert a white sedan 30 m ahead",
        {},
        "plan_tasks",
        {"tasks": [{"instruction": "~(sedan, white) 30 m ahead"}, {}, {}]},
    ),
    (
        "take car 12 out of the scene",
        {"partners": TWO},
        "plan_tasks",
        {"tasks": [{"instruction": "Remove partner 12."}]},
    ),
    (  # one predicate for two partners is no two clauses
        "make car 7 and car 12 more transparent",
        {"partners": TWO},
        "plan_tasks",
        {
            "tasks": [
                {"instruction": "Make partner 7 more transparent by 0.2."},
                {"instruction": "Make partner 12 more transparent by 0.2."},
            ]
        },
    ),
    (
        "make car 7 and car 12 50% transparent",
        {"partners": TWO},
        "plan_tasks",
        {"tasks": [{"instruction": "Set the opacity of partner 7 to 0.5."}, {"partner_id": "12"}]},
    ),
    (  # partners by description, each with its colour or the next one's
        "make the van blue and the hatchback red",
        {"partners": THREE},
        "plan_tasks",
        {"tasks": [{"instruction": "Paint partner 2 blue."}, {"instruction": "Paint partner 4 red."}]},
    ),
    (
        "make the van and the hatchback red",
        {"partners": THREE},
        "plan_tasks",
        {"tasks": [{"instruction": "Paint partner 2 red."}, {"instruction": "Paint partner 4 red."}]},
    ),
    (
        "make the van blue and the truck red",
        {"partners": THREE},
        "ask_user",
        {"question": "~car 3 (silver truck)"},
    ),
    (  # corrections that say which one
        "no, the other truck",
        AFTER_PAINTING_3,
        "plan_tasks",
        {"revert_last": True, "tasks": [{"partner_id": "5", "instruction": "Paint partner 5 green."}]},
    ),
    (
        "no, I meant the white hatchback",
        AFTER_PAINTING_3,
        "plan_tasks",
        {"revert_last": True, "tasks": [{"partner_id": "4"}]},
    ),
    (
        "not car 3, car 7",
        AFTER_PAINTING_3,
        "plan_tasks",
        {"revert_last": True, "tasks": [{"partner_id": "7", "instruction": "Paint partner 7 green."}]},
    ),
    (
        "make it a pickup",
        {"partners": TWO, "focus": "12"},
        "plan_tasks",
        {"tasks": [{"agent": "asset_management", "partner_id": "12", "instruction": "~'pickup'"}]},
    ),
    (
        "set the opacity of car 12 to 40%",
        {"partners": TWO},
        "plan_tasks",
        {"tasks": [{"instruction": "Set the opacity of partner 12 to 0.4."}]},
    ),
    (
        "use the jeep model for car 12",
        {"partners": TWO},
        "plan_tasks",
        {"tasks": [{"agent": "asset_management", "partner_id": "12", "instruction": "~'jeep'"}]},
    ),
    ("box all partners", {"partners": TWO}, "plan_tasks", {"tasks": [{"instruction": "Box all partners."}]}),
    (
        "let me see every partner hidden behind buildings",
        {"partners": TWO, "hidden": {"ids": ["12"], "definition": "x"}},
        "plan_tasks",
        {
            "tasks": [
                {"agent": "view_change", "partner_id": "12"},
                {"agent": "foreground_rendering", "partner_id": "12"},
            ]
        },
    ),
    (
        "show me all hidden cars",
        {"partners": TWO, "hidden": {"ids": [], "definition": "nothing is hidden"}},
        "reply",
        {"text": "~nothing is hidden"},
    ),
    # one among several described ("one of the trucks" is no plural), and "either"
    (
        "make one of the trucks red",
        {"partners": THREE},
        "ask_user",
        {"options": ["car 3 (silver truck)", "car 5 (black truck)"]},
    ),
    (
        "make either truck blue",
        {"partners": THREE},
        "ask_user",
        {"options": ["car 3 (silver truck)", "car 5 (black truck)"]},
    ),
    (
        "make either of the vans red",
        {"partners": THREE},
        "plan_tasks",
        {"tasks": [{"instruction": "Paint partner 2 red."}]},
    ),
    (  # a colour and a kind together pick one partner ("silver" alone fits two)
        "make the silver hatchback red",
        {"partners": SILVER},
        "plan_tasks",
        {"tasks": [{"instruction": "Paint partner 3 red."}]},
    ),
    ("make the silver one red", {"partners": SILVER}, "ask_user", {"question": "~car 2 (silver truck)"}),
    (  # a bare reference with a correcting word re-aims the last change
        "hmm, car 7 instead",
        AFTER_PAINTING_3,
        "plan_tasks",
        {"revert_last": True, "tasks": [{"partner_id": "7", "instruction": "Paint partner 7 green."}]},
    ),
    (
        "actually, the black truck",
        AFTER_PAINTING_3,
        "plan_tasks",
        {"revert_last": True, "tasks": [{"partner_id": "5"}]},
    ),
    (
        "car 4 instead please",
        AFTER_PAINTING_3,
        "plan_tasks",
        {"revert_last": True, "tasks": [{"partner_id": "4"}]},
    ),
    ("car 4 instead", {"partners": THREE}, "reply", {"text": "~no previous change"}),
    # distances in words, feet and yards become metres
    (
        "add a white sedan ten metres ahead",
        {},
        "plan_tasks",
        {
            "tasks": [
                {"instruction": "~10 m ahead and 0 m to the left of the ego"},
                {"agent": "perspective"},
                {"agent": "asset_management"},
            ]
        },
    ),
    (
        "add a bus 30 feet ahead and 10 feet to the right",
        {},
        "plan_tasks",
        {
            "tasks": [
                {"instruction": "~9.1 m ahead and 3 m to the right of the ego"},
                {"agent": "perspective"},
                {"agent": "asset_management"},
            ]
        },
    ),
    (
        "add a van twenty-five meters behind",
        {},
        "plan_tasks",
        {"tasks": [{"instruction": "~25 m behind"}, {"agent": "perspective"}, {"agent": "asset_management"}]},
    ),
    (  # two new partners in one command, the second without its own verb
        "spawn a bus 20 m ahead and a van 10 m behind",
        {},
        "plan_tasks",
        {
            "tasks": [
                {
                    "partner_id": "1",
                    "instruction": "Place partner 1 (bus) 20 m ahead and 0 m to the left of the ego.",
                },
                {"agent": "perspective", "partner_id": "1"},
                {"agent": "asset_management", "partner_id": "1"},
                {
                    "partner_id": "2",
                    "instruction": "Place partner 2 (van) 10 m behind and 0 m to the left of the ego.",
                },
                {"agent": "perspective", "partner_id": "2"},
                {"agent": "asset_management", "partner_id": "2"},
            ]
        },
    ),
    (
        "put a bus at 39.95715, 116.3109, and a van at 39.95712, 116.31071",
        {},
        "plan_tasks",
        {
            "tasks": [
                {"instruction": "~partner 1 (bus) at GPS 39.95715, 116.3109"},
                {"agent": "perspective"},
                {"agent": "asset_management"},
                {"instruction": "~partner 2 (van) at GPS 39.95712, 116.31071"},
                {"agent": "perspective"},
                {"agent": "asset_management"},
            ]
        },
    ),
    # moving a partner: by an offset from where it is, or to a place
    (
        "move car 7 5 m forward",
        {"partners": [{**TWO[0], "ego_xy": [12.4, -3.2]}, TWO[1]]},
        "plan_tasks",
        {
            "tasks": [
                {
                    "agent": "relative_pose",
                    "partner_id": "7",
                    "instruction": "Move partner 7 by 5 m ahead and 0 m to the left.",
                }
            ]
        },
    ),
    (
        "move it to 20 m ahead and 2 m to the left",
        {"partners": TWO, "focus": "12"},
        "plan_tasks",
        {"tasks": [{"partner_id": "12", "instruction": "~20 m ahead and 2 m to the left"}]},
    ),
    (  # the tool adds the offset to where the partner is; to a place, an unnamed axis is kept
        "move car 7 2 m to the left",
        {"partners": TWO},
        "plan_tasks",
        {"tasks": [{"instruction": "Move partner 7 by 0 m ahead and 2 m to the left."}]},
    ),
    (  # the instruction says what was asked; the tools work out where that puts the partner
        "move car 7 to 20 metres ahead",
        {"partners": [{**TWO[0], "ego_xy": [12.4, -3.2]}, TWO[1]]},
        "plan_tasks",
        {"tasks": [{"instruction": "Place partner 7 20 m ahead of the ego."}]},
    ),
    (
        "move car 7 5 m closer",
        {"partners": TWO},
        "plan_tasks",
        {"tasks": [{"instruction": "Move partner 7 5 m closer."}]},
    ),
    (
        "push car 7 10 m further away",
        {"partners": TWO},
        "plan_tasks",
        {"tasks": [{"instruction": "Move partner 7 10 m further away."}]},
    ),
    (
        "shift the van back 3 metres",
        {"partners": TWO},
        "plan_tasks",
        {
            "tasks": [
                {"partner_id": "12", "instruction": "Move partner 12 by 3 m behind and 0 m to the left."}
            ]
        },
    ),
    (
        "nudge car 7 half a metre to the right",
        {"partners": TWO},
        "plan_tasks",
        {"tasks": [{"instruction": "Move partner 7 by 0 m ahead and 0.5 m to the right."}]},
    ),
    ("move it", {"partners": TWO, "focus": "7"}, "ask_user", {"question": "~How far, and which way?"}),
    # a description that fits no partner acts on none (not on the one "it" means)
    ("delete the white sedan", {"partners": TWO, "focus": "7"}, "reply", {"text": "~No partner fits"}),
    ("make the green suv blue", {"partners": THREE, "focus": "4"}, "reply", {"text": "~No partner fits"}),
    (
        "hide a truck",
        {"partners": THREE},
        "ask_user",
        {"options": ["car 3 (silver truck)", "car 5 (black truck)"]},
    ),
    ("move car 9 2 m to the left", {"partners": TWO}, "reply", {"text": "~There is no car 9"}),
    (
        "move all partners 5 m forward",
        {"partners": [{**TWO[0], "ego_xy": [12.4, -3.2]}, {**TWO[1], "ego_xy": [-8, 2]}]},
        "plan_tasks",
        {
            "tasks": [
                {"instruction": "Move partner 7 by 5 m ahead and 0 m to the left."},
                {"instruction": "Move partner 12 by 5 m ahead and 0 m to the left."},
            ]
        },
    ),
    # hiding from the picture (kept in the scene) is not removing, and not "hidden behind a building"
    (
        "hide car 12",
        {"partners": TWO},
        "plan_tasks",
        {
            "tasks": [
                {
                    "agent": "foreground_rendering",
                    "partner_id": "12",
                    "instruction": "Hide partner 12 from the picture.",
                }
            ]
        },
    ),
    (
        "remove car 7 from the picture",
        {"partners": TWO},
        "plan_tasks",
        {"tasks": [{"agent": "foreground_rendering", "instruction": "Hide partner 7 from the picture."}]},
    ),
    (
        "show car 12 again",
        {"partners": [TWO[0], {**TWO[1], "shown": False}]},
        "plan_tasks",
        {"tasks": [{"instruction": "Show partner 12 in the picture again."}]},
    ),
    (
        "show car 12",
        {"partners": [TWO[0], {**TWO[1], "shown": False}]},
        "plan_tasks",
        {"tasks": [{"instruction": "Show partner 12 in the picture again."}]},
    ),
    (  # in the picture but behind a building: "visible" means through it
        "make car 12 visible",
        {"partners": TWO, "hidden": {"ids": ["12"], "definition": "x"}},
        "plan_tasks",
        {
            "tasks": [
                {"agent": "view_change", "partner_id": "12"},
                {"agent": "foreground_rendering", "instruction": "Show partner 12 through occluders."},
            ]
        },
    ),
    (
        "list the partners",
        {"partners": [TWO[0], {**TWO[1], "shown": False}]},
        "reply",
        {"text": "~car 12 (black van, hidden from the picture)"},
    ),
    # more ways to hide from the picture (never a removal) and to draw again
    (
        "take car 12 out of the picture",
        {"partners": TWO},
        "plan_tasks",
        {"tasks": [{"instruction": "Hide partner 12 from the picture."}]},
    ),
    (
        "remove car 12 from the view",
        {"partners": TWO},
        "plan_tasks",
        {"tasks": [{"instruction": "Hide partner 12 from the picture."}]},
    ),
    (
        "get rid of car 12 in the picture for now",
        {"partners": TWO},
        "plan_tasks",
        {"tasks": [{"instruction": "Hide partner 12 from the picture."}]},
    ),
    (
        "make car 12 invisible",
        {"partners": TWO},
        "plan_tasks",
        {"tasks": [{"instruction": "Hide partner 12 from the picture."}]},
    ),
    (
        "don't render car 12",
        {"partners": TWO},
        "plan_tasks",
        {"tasks": [{"instruction": "Hide partner 12 from the picture."}]},
    ),
    (
        "hide all but car 4",
        {"partners": THREE},
        "plan_tasks",
        {"tasks": [{"partner_id": "3"}, {"partner_id": "5"}, {"partner_id": "7"}, {"partner_id": "2"}]},
    ),
    ("hide everything", {"partners": TWO, "focus": "7"}, "plan_tasks", {"tasks": [{"partner_id": "all"}]}),
    *[
        (
            wording,
            {"partners": [TWO[0], {**TWO[1], "shown": False}]},
            "plan_tasks",
            {"tasks": [{"instruction": "Show partner 12 in the picture again."}]},
        )
        for wording in (
            "put car 12 back",
            "stop hiding car 12",
            "start drawing car 12 again",
            "put the van back in the picture",
        )
    ],
    ("bring back car 9", {"partners": TWO}, "reply", {"text": "~'undo' brings it back"}),
    (  # "show" a partner behind a building: through it
        "show car 12",
        {"partners": TWO, "hidden": {"ids": ["12"], "definition": "x"}},
        "plan_tasks",
        {"tasks": [{"agent": "view_change"}, {"instruction": "Show partner 12 through occluders."}]},
    ),
    # the last change for one more partner
    (
        "and car 7 too",
        AFTER_PAINTING_3,
        "plan_tasks",
        {"revert_last": False, "tasks": [{"partner_id": "7", "instruction": "Paint partner 7 green."}]},
    ),
    ("also the van", AFTER_PAINTING_3, "plan_tasks", {"revert_last": False, "tasks": [{"partner_id": "2"}]}),
    (
        "same for car 4",
        AFTER_PAINTING_3,
        "plan_tasks",
        {"revert_last": False, "tasks": [{"partner_id": "4"}]},
    ),
    ("wait, car 4", AFTER_PAINTING_3, "plan_tasks", {"revert_last": True, "tasks": [{"partner_id": "4"}]}),
    # questions about several partners, and about a colour
    (
        "where are car 7 and car 12",
        {"partners": [{**TWO[0], "ego_xy": [12.4, 0.2]}, {**TWO[1], "ego_xy": [-3, 4]}]},
        "reply",
        {
            "text": (
                "Car 7 (red suv) is 12 m ahead, out of view, not counted as hidden; car 12 (black van) is "
                "3 m behind and 4 m to the left, out of view, not counted as hidden."
            )
        },
    ),
    ("what colour is car 12", {"partners": TWO}, "reply", {"text": "Car 12 (black van) is black."}),
    # two actions in one sentence: each on its own partner
    (
        "make car 7 red and hide car 12",
        {"partners": TWO},
        "plan_tasks",
        {
            "tasks": [
                {"partner_id": "7", "instruction": "Paint partner 7 red."},
                {"partner_id": "12", "instruction": "Hide partner 12 from the picture."},
            ]
        },
    ),
    (
        "remove car 12 and hide car 7",
        {"partners": TWO},
        "plan_tasks",
        {
            "tasks": [
                {"partner_id": "12", "instruction": "Remove partner 12."},
                {"partner_id": "7", "instruction": "Hide partner 7 from the picture."},
            ]
        },
    ),
    (
        "move car 7 2 m left and hide car 12",
        {"partners": TWO},
        "plan_tasks",
        {
            "tasks": [
                {"partner_id": "7", "instruction": "Move partner 7 by 0 m ahead and 2 m to the left."},
                {"partner_id": "12", "instruction": "Hide partner 12 from the picture."},
            ]
        },
    ),
    (
        "hide car 7. make car 12 blue.",
        {"partners": TWO},
        "plan_tasks",
        {
            "tasks": [
                {"partner_id": "7", "agent": "foreground_rendering"},
                {"partner_id": "12", "agent": "asset_management"},
            ]
        },
    ),
    (
        "make car 7 blue, then undo",
        {"partners": TWO},
        "reply",
        {"text": "~and nothing else in the same command"},
    ),
    # exclusions and negations
    ("don't hide car 7", {"partners": TWO}, "reply", {"text": "~stays in the picture"}),
    (
        "don't hide car 12",
        {"partners": [TWO[0], {**TWO[1], "shown": False}]},
        "plan_tasks",
        {"tasks": [{"instruction": "Show partner 12 in the picture again."}]},
    ),
    (
        "hide every truck except car 5",
        {"partners": THREE},
        "plan_tasks",
        {"tasks": [{"partner_id": "3", "instruction": "Hide partner 3 from the picture."}]},
    ),
    ("hide all trucks but car 5", {"partners": THREE}, "plan_tasks", {"tasks": [{"partner_id": "3"}]}),
    (
        "hide the trucks except the black one",
        {"partners": THREE},
        "plan_tasks",
        {"tasks": [{"partner_id": "3"}]},
    ),
    (
        "make every partner red except the trucks",
        {"partners": THREE},
        "plan_tasks",
        {"tasks": [{"partner_id": "7"}, {"partner_id": "2"}, {"partner_id": "4"}]},
    ),
    (
        "make car 3 blue but leave car 7 alone",
        {"partners": THREE},
        "plan_tasks",
        {"tasks": [{"instruction": "Paint partner 3 blue."}]},
    ),
    ("hide car 3 but keep car 7", {"partners": THREE}, "plan_tasks", {"tasks": [{"partner_id": "3"}]}),
    (
        "show car 12 through the building but not car 7",
        {"partners": TWO},
        "plan_tasks",
        {"tasks": [{"agent": "view_change"}, {"instruction": "Show partner 12 through occluders."}]},
    ),
    (
        "make car 7 green, not blue",
        {"partners": TWO},
        "plan_tasks",
        {"tasks": [{"instruction": "Paint partner 7 green."}]},
    ),
    # where a partner is, as a description
    (
        "hide the nearest partner",
        {"partners": PLACED, "focus": "2"},
        "plan_tasks",
        {"tasks": [{"partner_id": "4"}]},
    ),
    (
        "make the farthest partner red",
        {"partners": PLACED, "focus": "3"},
        "plan_tasks",
        {"tasks": [{"partner_id": "5"}]},
    ),
    ("make the closest truck white", {"partners": PLACED}, "plan_tasks", {"tasks": [{"partner_id": "4"}]}),
    (
        "hide the car in front of us",
        {"partners": PLACED, "focus": "2"},
        "ask_user",
        {"options": ["car 2 (green van)", "car 3 (silver hatchback)", "car 4 (black truck)"]},
    ),
    ("remove the suv behind us", {"partners": PLACED}, "plan_tasks", {"tasks": [{"partner_id": "5"}]}),
    (
        "hide the car on the right",
        {"partners": PLACED},
        "ask_user",
        {"options": ["car 4 (black truck)", "car 5 (silver suv)"]},
    ),
    ("hide the car on the left", {"partners": PLACED}, "plan_tasks", {"tasks": [{"partner_id": "3"}]}),
    (
        "hide every truck",
        {"partners": THREE},
        "plan_tasks",
        {"tasks": [{"partner_id": "3"}, {"partner_id": "5"}]},
    ),
    # a GPS definition with its description before a comma
    (
        "car 9: white van, lat 39.9569 lon 116.3105, heading 45°, 5 by 2 by 2.2 m",
        {},
        "plan_tasks",
        {
            "tasks": [
                {
                    "instruction": (
                        "Place partner 9 (van, white) at GPS 39.9569, 116.3105 with heading 45 degrees."
                    )
                },
                {"instruction": "Box partner 9 with size 5 by 2 by 2.2 m."},
                {"instruction": "Choose the 3D asset for partner 9 matching 'white van'."},
            ]
        },
    ),
    (
        "add car 12, a black jeep, at 39.95705, 116.31075",
        {},
        "plan_tasks",
        {
            "tasks": [
                {"instruction": "~(jeep, black)"},
                {"agent": "perspective"},
                {"instruction": "~'black jeep'"},
            ]
        },
    ),
    # a correction after a change to two partners asks which; "not car N" names the one
    ("hmm, car 4 instead", AFTER_PAINTING_3_AND_7, "reply", {"text": "~say which one to change"}),
    (
        "not car 7, car 4",
        AFTER_PAINTING_3_AND_7,
        "plan_tasks",
        {
            "revert_last": True,
            "tasks": [{"partner_id": "3"}, {"partner_id": "4", "instruction": "Paint partner 4 green."}],
        },
    ),
    ("not car 5, car 2", AFTER_PAINTING_3, "reply", {"text": "~was not about car 5"}),
    (
        "and car 4 too",
        AFTER_PAINTING_3_AND_7,
        "plan_tasks",
        {"revert_last": False, "tasks": [{"partner_id": "4"}]},
    ),
    # a clause that asks for nothing to happen
    ("do not move car 7", {"partners": TWO}, "reply", {"text": "OK, nothing was changed."}),
    ("don't remove car 7", {"partners": TWO}, "reply", {"text": "OK, nothing was changed."}),
    ("please don't make car 7 red", {"partners": TWO}, "reply", {"text": "OK, nothing was changed."}),
    ("remove car 7 - no wait, don't", {"partners": TWO}, "reply", {"text": "OK, nothing was changed."}),
    ("no wait, don't", {"partners": TWO}, "reply", {"text": "OK, nothing was changed."}),
    ("wait, don't remove car 9", {"partners": TWO}, "reply", {"text": "~'undo' brings it back"}),
    (
        "don't remove car 7, make it blue",
        {"partners": TWO},
        "plan_tasks",
        {"tasks": [{"instruction": "Paint partner 7 blue."}]},
    ),
    (
        "make car 12 blue but don't remove it",
        {"partners": TWO},
        "plan_tasks",
        {"tasks": [{"instruction": "Paint partner 12 blue."}]},
    ),
    (
        "keep car 7, remove car 12",
        {"partners": TWO},
        "plan_tasks",
        {"tasks": [{"instruction": "Remove partner 12."}]},
    ),
    ("erase car 12", {"partners": TWO}, "plan_tasks", {"tasks": [{"instruction": "Remove partner 12."}]}),
    (
        "restore car 12",
        {"partners": [TWO[0], {**TWO[1], "shown": False}]},
        "plan_tasks",
        {"tasks": [{"instruction": "Show partner 12 in the picture again."}]},
    ),
    ("redo both", {}, "redo", {"steps": 2}),
    # a list of ids and descriptions: every one of them
    (
        "make the green van and the black truck blue",
        {"partners": THREE},
        "plan_tasks",
        {"tasks": [{"instruction": "Paint partner 2 blue."}, {"instruction": "Paint partner 5 blue."}]},
    ),
    (
        "hide the van and the truck",
        {"partners": THREE},
        "ask_user",
        {"options": ["car 3 (silver truck)", "car 5 (black truck)"]},
    ),
    (
        "hide the van and car 3",
        {"partners": THREE},
        "plan_tasks",
        {"tasks": [{"partner_id": "2"}, {"partner_id": "3"}]},
    ),
    (
        "show car 7 and the van through the building",
        {"partners": THREE},
        "plan_tasks",
        {
            "tasks": [
                {"agent": "view_change", "partner_id": "7"},
                {"agent": "foreground_rendering", "partner_id": "7"},
                {"agent": "view_change", "partner_id": "2"},
                {"agent": "foreground_rendering", "partner_id": "2"},
            ]
        },
    ),
    (  # "it" after a change to two partners: one of those two
        "make it red",
        {**AFTER_PAINTING_3_AND_7, "focus": "4"},
        "ask_user",
        {"options": ["car 3 (silver truck)", "car 7 (red suv)"]},
    ),
    (
        "hmm, car 4 instead",
        {**AFTER_PAINTING_3, "last_change_correctable": False},
        "reply",
        {"text": "~undone or redone"},
    ),
    (
        "make car 7 50% more transparent",
        {"partners": TWO},
        "plan_tasks",
        {"tasks": [{"instruction": "Make partner 7 more transparent by 0.5."}]},
    ),
    ("add two white sedans 30 m ahead", {}, "reply", {"text": "~one partner at a time"}),
    # a whole command after a correcting word, in place of the last change
    (
        "no, make car 7 blue instead",
        {**AFTER_PAINTING_3, "last_change_correctable": True},
        "plan_tasks",
        {"revert_last": True, "tasks": [{"instruction": "Paint partner 7 blue."}]},
    ),
    (
        "actually, remove car 7",
        AFTER_PAINTING_3,
        "plan_tasks",
        {"tasks": [{"instruction": "Remove partner 7."}]},
    ),
    ("and car 3 too", AFTER_PAINTING_3, "reply", {"text": "The last change was already about car 3."}),
    # positions with a kind, and in exclusions
    ("hide the farthest truck", {"partners": PLACED}, "plan_tasks", {"tasks": [{"partner_id": "6"}]}),
    (
        "hide every car except the nearest one",
        {"partners": PLACED},
        "plan_tasks",
        {"tasks": [{"partner_id": "2"}, {"partner_id": "3"}, {"partner_id": "5"}, {"partner_id": "6"}]},
    ),
    (
        "make the trucks red except the one behind us",
        {"partners": PLACED},
        "plan_tasks",
        {"tasks": [{"instruction": "Paint partner 4 red."}]},
    ),
    # both, as said: the graph skips what a removal leaves undoable (test_graph_sessions)
    (
        "make car 7 yellow and remove it",
        {"partners": TWO},
        "plan_tasks",
        {"tasks": [{"instruction": "Paint partner 7 yellow."}, {"instruction": "Remove partner 7."}]},
    ),
    (
        "don't hide car 7, hide car 12",
        {"partners": TWO},
        "plan_tasks",
        {"tasks": [{"instruction": "Hide partner 12 from the picture."}]},
    ),
    (
        "hide the truck and car 7",
        {"partners": THREE},
        "ask_user",
        {"options": ["car 3 (silver truck)", "car 5 (black truck)"]},
    ),
    (  # "no, the other one" after a change to one truck: the other truck
        "no, the other one",
        AFTER_PAINTING_3,
        "plan_tasks",
        {"revert_last": True, "tasks": [{"partner_id": "5", "instruction": "Paint partner 5 green."}]},
    ),
    ("hmm, car 7", AFTER_PAINTING_3, "plan_tasks", {"revert_last": True, "tasks": [{"partner_id": "7"}]}),
    ("undo", {}, "undo", {"steps": 1}),
    ("undo the last 3 changes", {}, "undo", {"steps": 3}),
    ("redo", {}, "redo", {"steps": 1}),
    (
        "no, the other car",
        {
            "partners": TWO,
            "last_tasks": [
                {"agent": "asset_management", "instruction": "Paint partner 7 green.", "partner_id": "7"}
            ],
        },
        "plan_tasks",
        {"revert_last": True, "tasks": [{"partner_id": "12", "instruction": "Paint partner 12 green."}]},
    ),
    ("make a video of the sequence", {}, "reply", {"text": "~not available"}),
    ("make a video at 5 fps", {"video": True}, "plan_tasks", {"tasks": [{"instruction": "~at 5 fps"}]}),
    ("gibberish words here", {}, "reply", {"text": "~did not understand"}),
    ("stitch it", {"stitched": False}, "plan_tasks", {"tasks": [{"instruction": "~rig 'street'"}]}),
]


@pytest.mark.parametrize(("text", "context", "tool", "args"), PLANS, ids=[p[0][:40] for p in PLANS])
def test_planner_understands(text, context, tool, args):
    name, actual = plan(text, **context)
    assert name == tool, (name, actual)
    problems = matches(args, actual)
    assert not problems, (problems, actual)


SPECIALISTS = [
    (
        "relative_pose",
        "Place partner 7 (suv, red) at GPS 39.95712, 116.31071 with heading 92 degrees.",
        "place_partner_gps",
        {"partner_id": "7", "lat": 39.95712, "lon": 116.31071, "heading_deg": 92, "colour": "red"},
    ),
    (
        "relative_pose",
        "put car 3 at latitude 39.9573, longitude 116.3101",
        "place_partner_gps",
        {"partner_id": "3", "lat": 39.9573, "lon": 116.3101},
    ),
    (
        "relative_pose",
        "Place partner 8 (sedan, white) 30 m ahead and 5 m to the left of the ego.",
        "place_partner_relative",
        {"partner_id": "8", "ahead_m": 30, "left_m": 5, "category": "sedan"},
    ),
    (
        "relative_pose",
        "Load partners from file 'street-partners'.",
        "load_partners_file",
        {"file": "street-partners"},
    ),
    ("relative_pose", "Remove partner 12.", "remove_partner", {"partner_id": "12"}),
    (
        "perspective",
        "Box partner 7 with size 4.7 by 1.9 by 1.7 m.",
        "measure_box",
        {"partner_id": "7", "length_m": 4.7, "width_m": 1.9, "height_m": 1.7},
    ),
    ("perspective", "Box all partners.", "measure_box", {"partner_id": "all"}),
    (
        "asset_management",
        "Use the 'milk truck' model for partner 7.",
        "choose_asset",
        {"partner_id": "7", "description": "milk truck"},
    ),
    ("asset_management", "Paint partner 7 blue.", "set_colour", {"partner_id": "7", "colour": "blue"}),
    ("view_change", "Compute the render view of partner 7.", "compute_view", {"partner_id": "7"}),
    (
        "foreground_rendering",
        "Make partner 7 more transparent by 0.2.",
        "set_render_style",
        {"partner_id": "7", "opacity_change": -0.2},
    ),
    (
        "foreground_rendering",
        "Show partner 5 through occluders.",
        "set_render_style",
        {"partner_id": "5", "see_through": True},
    ),
    (
        "relative_pose",
        "Move partner 3 by 5 m ahead and 2 m to the right.",
        "move_partner",
        {"partner_id": "3", "ahead_m": 5, "left_m": -2},
    ),
    (
        "relative_pose",
        "Move partner 3 5 m closer.",
        "move_partner",
        {"partner_id": "3", "closer_m": 5},
    ),
    (
        "relative_pose",
        "Move partner 3 10 m further away.",
        "move_partner",
        {"partner_id": "3", "closer_m": -10},
    ),
    (
        "relative_pose",
        "Place partner 3 20 m ahead of the ego.",
        "place_partner_relative",
        {"partner_id": "3", "ahead_m": 20},
    ),
    (
        "relative_pose",
        "Turn partner 3 by 90 degrees anticlockwise.",
        "turn_partner",
        {"partner_id": "3", "by_deg": -90},
    ),
    (
        "relative_pose",
        "Turn partner 3 by 180 degrees clockwise.",
        "turn_partner",
        {"partner_id": "3", "by_deg": 180},
    ),
    (
        "foreground_rendering",
        "Hide partner 3 from the picture.",
        "set_render_style",
        {"partner_id": "3", "shown": False},
    ),
    (
        "foreground_rendering",
        "Show partner 3 in the picture again.",
        "set_render_style",
        {"partner_id": "3", "shown": True},
    ),
    (
        "background_stitching",
        "Stitch the surround view from rig 'street' with method identity.",
        "stitch_surround_view",
        {"rig": "street", "method": "identity"},
    ),
]


@pytest.mark.parametrize(
    ("agent", "instruction", "tool", "args"), SPECIALISTS, ids=[s[1][:40] for s in SPECIALISTS]
)
def test_specialists_turn_one_instruction_into_arguments(agent, instruction, tool, args):
    name, actual = specialist_call(agent, instruction, {"files": FILES})
    assert name == tool
    assert not matches(args, actual), actual


def test_after_a_tool_error_it_answers_in_words():
    model = RulesChatModel()
    message = model.invoke(
        [
            HumanMessage("Remove partner 12."),
            ToolMessage("Error: no partner 12", tool_call_id="x", status="error"),
        ]
    )
    assert not message.tool_calls and "no partner 12" in message.content


def test_deterministic():
    first = plan("add a white sedan 30 m ahead and 5 m to the left")
    assert all(plan("add a white sedan 30 m ahead and 5 m to the left") == first for _ in range(3))


def test_bind_tools_passes_openai_schemas():
    bound = RulesChatModel().bind_tools(planner_tools())
    names = [t["function"]["name"] for t in bound.kwargs["tools"]]
    assert names == ["plan_tasks", "ask_user", "undo", "redo", "reply"]


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("add a sedan ten metres ahead", "add a sedan 10 metres ahead"),
        ("twenty-five meters behind and three m left", "25 meters behind and 3 m left"),
        ("30 feet ahead", "9.1 m ahead"),
        ("a 40 ft truck", "a 12.2 m truck"),
        ("5 yards to the left", "4.6 m to the left"),
        ("make one of the trucks red", "make one of the trucks red"),  # no unit: not a distance
        ("car two is 20 m ahead", "car two is 20 m ahead"),
    ],
)
def test_metric_distances(text, expected):
    assert metric_distances(text) == expected


def _answered(command: str, answer: str, question: str = "Which partner do you mean?", **context):
    """The plan after the user answered the planner's question ``which partner?``."""
    model = RulesChatModel().bind_tools(planner_tools())
    message = model.invoke(
        [
            SystemMessage("prompt\n" + _context(**context)),
            HumanMessage(command),
            AIMessage(question),
            HumanMessage(answer),
        ]
    )
    return message.tool_calls[0]["name"], message.tool_calls[0]["args"]


def test_an_answer_keeps_the_rest_of_the_command():
    """'make the van blue and the truck red' -> which truck? -> 'car 5': the van is painted too."""
    name, args = _answered("make the van blue and the truck red", "car 5", partners=THREE)
    assert name == "plan_tasks"
    assert [t["instruction"] for t in args["tasks"]] == ["Paint partner 2 blue.", "Paint partner 5 red."]


def test_an_axis_the_instruction_does_not_name_is_left_to_the_tool():
    """'Place partner 3 20 m ahead of the ego.': no left_m, so the partner keeps its side offset."""
    name, args = specialist_call("relative_pose", "Place partner 3 20 m ahead of the ego.", {"files": FILES})
    assert (name, args) == ("place_partner_relative", {"partner_id": "3", "ahead_m": 20})


def test_after_an_undo_a_command_with_instead_takes_nothing_back():
    name, args = plan("no, make car 7 blue instead", **AFTER_PAINTING_3, last_change_correctable=False)
    assert (name, args.get("revert_last")) == ("plan_tasks", None)
    assert [t["instruction"] for t in args["tasks"]] == ["Paint partner 7 blue."]


def test_an_answer_keeps_the_rest_of_a_list():
    """'hide the van and the truck' -> which truck? -> 'car 5': the van is hidden too."""
    name, args = _answered("hide the van and the truck", "car 5", partners=THREE)
    assert name == "plan_tasks"
    assert [t["partner_id"] for t in args["tasks"]] == ["2", "5"]


def test_a_command_in_place_of_a_removal_is_planned_on_the_scene_before_it():
    """'remove car 12', then 'no, just hide it': car 12 comes back (revert_last) and is hidden."""
    removed = {
        "partners": [TWO[0]],
        "last_tasks": [{"agent": "relative_pose", "instruction": "Remove partner 12.", "partner_id": "12"}],
        "last_change_correctable": True,
    }
    name, args = plan("no, just hide it", **removed)
    assert (name, args["revert_last"]) == ("plan_tasks", True)
    assert [t["instruction"] for t in args["tasks"]] == ["Hide partner 12 from the picture."]


@pytest.mark.parametrize(
    ("text", "answer", "about"),
    [
        ("where is the black truck?", "Car 4 (black truck) is 6 m ahead and 4 m to the right", ["4"]),
        (
            "how far is the black truck",
            "Car 4 (black truck) is 7 m away (6 m ahead and 4 m to the right)",
            ["4"],
        ),
        (
            "how far away is car 5?",
            "Car 5 (silver suv) is 41 m away (40 m behind and 8 m to the right)",
            ["5"],
        ),
        ("what colour is the van", "Car 2 (green van) is green", ["2"]),
        ("is the van hidden?", "Car 2 (green van) is not counted as hidden", ["2"]),
        ("where are the trucks", "Car 4 (black truck) is 6 m ahead", ["4", "6"]),
    ],
)
def test_a_question_names_the_partner_it_is_about(text, answer, about):
    """Answered from the scene; one partner asked about becomes what 'it' means next."""
    name, args = plan(text, partners=PLACED, focus="3")
    assert name == "reply"
    assert answer in args["text"], args
    assert args["about"] == about


def test_a_question_that_could_mean_two_partners_answers_for_both():
    """It asked which truck; a question changes nothing, so both are answered ('one of the trucks'
    still asks)."""
    name, args = plan("where is the truck?", partners=PLACED)
    assert name == "reply" and args["about"] == ["4", "6"], args
    assert args["text"].startswith("Car 4 (black truck) is 6 m ahead"), args
    assert plan("what colour is one of the trucks?", partners=PLACED)[0] == "ask_user"


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("make car 3 the same colour as car 4", ("plan_tasks", "Paint partner 3 black.")),
        ("paint car 7 the colour of the van", ("plan_tasks", "Paint partner 7 green.")),
        (
            "make it the same colour as the truck",
            ("reply", "'the truck' could be car 3 (silver truck) or car 5"),
        ),
        ("make car 7 the same colour as car 9", ("reply", "'car 9' fits no partner")),
    ],
)
def test_a_colour_copied_from_another_partner(text, expected):
    partners = [*THREE[:3], {**THREE[3]}, {"id": "4", "category": "hatchback", "color": "black"}]
    name, args = plan(text, partners=partners, focus="7")
    assert name == expected[0]
    found = args["tasks"][0]["instruction"] if name == "plan_tasks" else args["text"]
    assert expected[1] in found, args


@pytest.mark.parametrize(
    "text",
    ["i want car 7 in pink", "I would like car 7 to be pink", "can car 7 be pink?", "car 7 in pink please"],
)
def test_a_colour_wished_for(text):
    name, args = plan(text, partners=THREE)
    assert name == "plan_tasks" and [t["instruction"] for t in args["tasks"]] == ["Paint partner 7 pink."]


@pytest.mark.parametrize(
    "text", ["no, blue", "blue instead", "actually blue", "I meant blue", "not green, blue", "make that blue"]
)
def test_a_colour_alone_after_a_colour_change_corrects_it(text):
    name, args = plan(text, focus="3", last_change_correctable=True, **AFTER_PAINTING_3)
    assert name == "plan_tasks" and args.get("revert_last") is True, args
    assert [t["instruction"] for t in args["tasks"]] == ["Paint partner 3 blue."]


@pytest.mark.parametrize("text", ["blue", "blue please", "in dark blue"])
def test_a_colour_alone_paints_what_it_means(text):
    name, args = plan(text, partners=THREE, focus="7", last_tasks=AFTER_PAINTING_3["last_tasks"])
    assert name == "plan_tasks" and not args.get("revert_last"), args
    assert [t["partner_id"] for t in args["tasks"]] == ["7"]
    assert "blue" in args["tasks"][0]["instruction"]


def test_a_word_alone_that_is_no_colour_is_not_painted():
    for text in ("no, blue car", "actually not car 2, blue", "please"):
        name, args = plan(text, partners=THREE, focus="7")
        assert name != "plan_tasks" or not any("Paint" in t["instruction"] for t in args["tasks"]), (
            text,
            args,
        )


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("car 3 yellow, car 5 white", {"3": "yellow", "5": "white"}),
        ("car 7 dark blue and car 2 red please", {"7": "dark blue", "2": "red"}),
        ("car 4 in pink", {"4": "pink"}),
    ],
)
def test_partners_listed_with_their_colours_and_no_verb(text, expected):
    name, args = plan(text, partners=THREE)
    assert name == "plan_tasks"
    assert {t["partner_id"]: t["instruction"] for t in args["tasks"]} == {
        i: f"Paint partner {i} {c}." for i, c in expected.items()
    }


def test_a_partner_named_with_a_word_that_is_no_colour_is_not_painted():
    name, args = plan("car 3 truck, car 5 white", partners=THREE)
    assert name != "plan_tasks" or not any("Paint partner 3" in t["instruction"] for t in args["tasks"])


def test_make_it_match_another_partner_copies_its_colour():
    name, args = plan("make car 3 match car 2", partners=THREE)
    assert name == "plan_tasks" and [t["instruction"] for t in args["tasks"]] == ["Paint partner 3 green."]


@pytest.mark.parametrize(
    ("answer", "ids"),
    [
        ("both", ["3", "5"]),
        ("both of them", ["3", "5"]),
        ("the second one", ["5"]),
        ("the first", ["3"]),
        ("car 3 and car 5", ["3", "5"]),
        ("the black one", ["5"]),
        ("the last one", ["5"]),
    ],
)
def test_answers_that_pick_among_the_partners_offered(answer, ids):
    question = "Which partner do you mean: car 3 (silver truck), car 5 (black truck)?"
    name, args = _answered("make the truck red", answer, question=question, partners=THREE)
    assert name == "plan_tasks"
    assert [t["partner_id"] for t in args["tasks"]] == ids


def test_both_names_nobody_without_a_question_that_offered_partners():
    name, args = _answered("make the truck red", "both", partners=THREE)
    assert name == "reply" and "which partner you mean" in args["text"]


SILVERS = [
    {"id": "2", "category": "truck", "color": "silver"},
    {"id": "3", "category": "hatchback", "color": "silver"},
    {"id": "5", "category": "suv", "color": "silver"},
]


@pytest.mark.parametrize(
    ("answer", "ids"), [("both", None), ("the two", None), ("all three", ["2", "3", "5"])]
)
def test_a_count_in_the_answer_must_fit_the_partners_offered(answer, ids):
    """'both' when three were offered names none of them (it painted all three)."""
    question = (
        "Which partner do you mean: car 2 (silver truck), car 3 (silver hatchback), car 5 (silver suv)?"
    )
    name, args = _answered("make the silver car red", answer, question=question, partners=SILVERS)
    if ids is None:
        assert name == "reply" and "which partner you mean" in args["text"], args
    else:
        assert name == "plan_tasks" and [t["partner_id"] for t in args["tasks"]] == ids


def test_a_taxi_is_a_sedan():
    name, args = plan("add a taxi 20 m ahead", partners=TWO)
    assert name == "plan_tasks"
    assert "(sedan)" in args["tasks"][0]["instruction"], args


@pytest.mark.parametrize(
    ("text", "kept"), [("no, just the suv", "7"), ("no, only car 3", "3"), ("just car 7", "7")]
)
def test_just_one_of_the_partners_of_the_last_change(text, kept):
    """After a change to cars 3 and 7, 'no, just the suv' takes it back and does it for car 7 only."""
    name, args = plan(text, **AFTER_PAINTING_3_AND_7, last_change_correctable=True)
    assert (name, args.get("revert_last")) == ("plan_tasks", True), args
    assert [t["instruction"] for t in args["tasks"]] == [f"Paint partner {kept} green."]


@pytest.mark.parametrize(
    ("text", "answer"),
    [
        ("is car 3 red?", "No: car 3 (silver truck) is silver."),
        ("is car 5 black", "Yes: car 5 (black truck) is black."),
        ("is the suv red or silver?", "Car 7 (red suv) is red."),
        ("what's the colour of the van", "Car 2 (green van) is green."),
        ("is car 7 see-through?", "Car 7 (red suv) is shown through the buildings."),
        (
            "is the van in view?",
            "Car 2 (green van) is out of every camera's view, but taken out of the picture",
        ),
        (
            "is car 2 hidden?",
            "Car 2 (green van) is taken out of the picture (not drawn; not behind a building).",
        ),
    ],
)
def test_yes_no_questions_answer_what_they_ask(text, answer):
    partners = [*THREE[:2], {**THREE[2], "see_through": True}, {**THREE[3], "shown": False}]
    name, args = plan(text, partners=partners)
    assert name == "reply" and args["text"].startswith(answer), args


@pytest.mark.parametrize(
    ("text", "tool", "expected"),
    [
        ("I don't want car 7 pink", "reply", "OK, nothing was changed."),
        ("i don't want to see car 7", "plan_tasks", "Hide partner 7 from the picture."),
        ("give car 7 the colour of car 12", "plan_tasks", "Paint partner 7 black."),
        ("use the colour of car 12 for car 7", "plan_tasks", "Paint partner 7 black."),
    ],
)
def test_wishes_and_negated_wishes(text, tool, expected):
    name, args = plan(text, partners=TWO)
    assert name == tool
    assert (args["tasks"][0]["instruction"] if tool == "plan_tasks" else args["text"]) == expected, args


def test_the_silver_cars_are_all_of_them():
    name, args = plan("make the silver cars red", partners=PLACED)
    assert name == "plan_tasks" and [t["partner_id"] for t in args["tasks"]] == ["3", "5", "6"]


def test_a_bare_dont_takes_back_the_change_just_made():
    assert plan("actually, don't", partners=TWO, last_change_correctable=True) == ("undo", {"steps": 1})
    assert plan("no, don't", partners=TWO, last_change_correctable=False) == (
        "reply",
        {"text": "OK, nothing was changed."},
    )


def test_neither_as_an_answer_changes_nothing():
    question = "Which partner do you mean: car 3 (silver truck), car 5 (black truck)?"
    name, args = _answered("make the truck red", "neither", question=question, partners=THREE)
    assert (name, args["text"]) == ("reply", "OK, nothing was changed.")


def test_them_after_a_question_about_several_partners_means_those():
    """'where are the trucks?' then 'make them yellow': the trucks, not the last change's partners;
    'make it red' after it asks which of them."""
    context = {**AFTER_PAINTING_3_AND_7, "asked_about": ["3", "5"]}
    name, args = plan("make them yellow", **context)
    assert name == "plan_tasks" and [t["partner_id"] for t in args["tasks"]] == ["3", "5"]
    name, args = plan("make it red", **context, focus="7")
    assert name == "ask_user" and args["options"] == ["car 3 (silver truck)", "car 5 (black truck)"]
    name, args = plan("make it red", **{**context, "asked_about": ["2"]}, focus="2")
    assert [t["partner_id"] for t in args["tasks"]] == ["2"]


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("move car 12 back 3 m and car 7 forward 3 m", ["by 3 m behind", "by 3 m ahead"]),
        ("move the van forward 5m and the suv backward 5m", ["by 5 m ahead", "by 5 m behind"]),
    ],
)
def test_two_moves_in_one_command_keep_their_own_directions(text, expected):
    name, args = plan(text, partners=TWO)
    assert name == "plan_tasks"
    assert [t["partner_id"] for t in args["tasks"]] == ["12", "7"]
    assert all(e in t["instruction"] for e, t in zip(expected, args["tasks"], strict=True)), args


def test_a_move_with_no_way_or_distance_asks_how():
    name, args = plan("move the van backwards", partners=TWO)
    assert name == "ask_user" and args["question"].startswith("How far, and which way?")


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("make the motorbike red", "No partner fits 'the motorbike'"),
        ("make the big one blue", "No partner fits 'the big one'"),
    ],
)
def test_a_description_no_partner_fits_is_not_it(text, expected):
    """With a focus on car 7, 'the motorbike' must not paint car 7."""
    name, args = plan(text, partners=TWO, focus="7")
    assert name == "reply" and args["text"].startswith(expected), args


@pytest.mark.parametrize(
    ("text", "ids"),
    [
        ("make teh van blue", ["2"]),
        ("make the hatchbak yellow", ["4"]),
        ("use the milk truck model for the van", ["2"]),
        ("put the jeep model on the suv", ["7"]),
        ("turn off x-ray for all", ["all"]),
    ],
)
def test_descriptions_with_typos_or_after_other_words(text, ids):
    name, args = plan(text, partners=THREE, focus="3")
    assert name == "plan_tasks" and [t["partner_id"] for t in args["tasks"]][-1:] == ids[-1:], args


def test_them_after_a_change_to_every_partner_is_every_partner():
    last = [
        {
            "agent": "foreground_rendering",
            "instruction": "Show partner all through occluders.",
            "partner_id": "all",
        }
    ]
    name, args = plan("stop showing them through buildings", partners=TWO, last_tasks=last)
    assert name == "plan_tasks" and {t["partner_id"] for t in args["tasks"]} == {"7", "12"}


@pytest.mark.parametrize(
    ("text", "answer"),
    [
        ("is car 7 a truck?", "No: car 7 (red suv) is a suv."),
        ("is car 12 a van", "Yes: car 12 (black van) is a van."),
        ("is car 12 boxed?", "Car 12 (black van) is not boxed."),
        ("what model does car 7 use?", "Car 7 (red suv) uses the suv model."),
        ("whats the colour of car 12?", "Car 12 (black van) is black."),
    ],
)
def test_more_yes_no_and_model_questions(text, answer):
    partners = [{**TWO[0], "asset": "suv", "boxed": True}, TWO[1]]
    assert plan(text, partners=partners) == ("reply", {"text": answer, "about": [explicit_ids(text)[0]]})


@pytest.mark.parametrize(
    ("text", "answer"),
    [
        ("which cars are silver?", "Car 3 (silver hatchback); car 5 (silver suv); car 6 (silver truck)."),
        ("which car is closest?", "Car 4 (black truck)."),
        ("which ones are trucks", "Car 4 (black truck); car 6 (silver truck)."),
        ("which cars are red?", "None of the 5 partners fits 'red'."),
    ],
)
def test_which_partners_fit(text, answer):
    name, args = plan(text, partners=PLACED)
    assert (name, args["text"]) == ("reply", answer)


@pytest.mark.parametrize(
    ("text", "tasks"),
    [
        ("partner 12 is at 39.95715N 116.31065E, grey sedan, heading east", 3),
        ("mark car 14 at 39.9572, 116.3107 but don't box it", 1),
        ("car 13: blue hatchback, lat=39.95700, lon=116.31080, hdg 45, 4.2x1.8x1.5", 3),
    ],
)
def test_gps_definitions_in_other_orders(text, tasks):
    name, args = plan(text, partners=TWO)
    assert name == "plan_tasks" and len(args["tasks"]) == tasks, args
    first = args["tasks"][0]["instruction"]
    if "grey" in text:
        assert first.startswith(
            "Place partner 12 (sedan, grey) at GPS 39.95715, 116.31065 with heading 90"
        ), first
    if "hdg" in text:
        assert first.endswith("with heading 45 degrees."), first


def test_a_little_transparent_is_a_step():
    name, args = plan("make car 7 red and a little transparent", partners=TWO)
    assert [t["instruction"] for t in args["tasks"]] == [
        "Paint partner 7 red.",
        "Make partner 7 more transparent by 0.1.",
    ]


def test_the_one_behind_the_building_as_an_answer():
    question = "Which partner do you mean: car 3 (silver truck), car 5 (black truck)?"
    model = RulesChatModel().bind_tools(planner_tools())
    message = model.invoke(
        [
            SystemMessage("prompt\n" + _context(partners=THREE, hidden={"ids": ["5"], "definition": "x"})),
            HumanMessage("make the truck red"),
            AIMessage(question),
            HumanMessage("the one behind the building"),
        ]
    )
    assert [t["partner_id"] for t in message.tool_calls[0]["args"]["tasks"]] == ["5"]


@pytest.mark.parametrize(
    ("text", "moves"),
    [
        ("move car 12 forward and car 7 back by 2 m", ["12: 2 m ahead and 0 m", "7: 2 m behind and 0 m"]),
        (
            "move car 12 left and car 7 right by 2 m",
            ["12: 0 m ahead and 2 m to the left", "7: 0 m ahead and 2 m to the right"],
        ),
        (
            "move car 12 5 m forward and car 7 3 m to the left",
            ["12: 5 m ahead and 0 m", "7: 0 m ahead and 3 m to the left"],
        ),
        ("move car 12 and car 7 2 m back", ["12: 2 m behind and 0 m", "7: 2 m behind and 0 m"]),
        (
            "move car 12 3 metres left, then car 7 2 metres forward",
            ["12: 0 m ahead and 3 m", "7: 2 m ahead and 0 m"],
        ),
    ],
)
def test_moves_of_two_partners_in_one_command(text, moves):
    name, args = plan(text, partners=TWO)
    assert name == "plan_tasks", args
    said = [f"{t['partner_id']}: {t['instruction'].split(' by ', 1)[1]}" for t in args["tasks"]]
    assert all(s.startswith(m) for s, m in zip(said, moves, strict=True)), said


@pytest.mark.parametrize(
    ("text", "instructions"),
    [
        ("don't remove car 7, just hide it", ["Hide partner 7 from the picture."]),
        ("keep car 7 but remove car 12", ["Remove partner 12."]),
        ("is it possible to hide car 12?", ["Hide partner 12 from the picture."]),
        ("what colour is car 12? make it red", ["Paint partner 12 red."]),
        (
            "use the sedan model for all cars",
            ["Use the 'sedan' model for partner 7.", "Use the 'sedan' model for partner 12."],
        ),
    ],
)
def test_commands_inside_other_words(text, instructions):
    name, args = plan(text, partners=TWO, focus="7")
    assert name == "plan_tasks" and [t["instruction"] for t in args["tasks"]] == instructions, args


def test_which_question_then_a_command_about_its_answer():
    name, args = plan(
        "which one is behind the building? make it see-through",
        partners=TWO,
        focus="7",
        hidden={"ids": ["12"], "definition": "x"},
    )
    assert name == "plan_tasks" and {t["partner_id"] for t in args["tasks"]} == {"12"}, args


@pytest.mark.parametrize(
    "text", ["which one is behind the building?", "what's behind the building?", "what if car 12 was red"]
)
def test_a_question_changes_nothing(text):
    assert plan(text, partners=TWO, hidden={"ids": ["12"], "definition": "x"})[0] == "reply"


def test_one_truck_asks_which_truck():
    name, args = plan("hide one truck", partners=THREE, focus="7")
    assert name == "ask_user" and args["options"] == ["car 3 (silver truck)", "car 5 (black truck)"]


def test_it_after_a_question_about_two_partners_asks_which():
    name, args = plan("make it blue", partners=THREE, focus="5", asked_about=["3", "5"])
    assert name == "ask_user" and args["options"] == ["car 3 (silver truck)", "car 5 (black truck)"]


@pytest.mark.parametrize(
    ("text", "instructions"),
    [
        ("show all partners", ["Show partner 12 in the picture again."]),
        ("only show car 12", ["Hide partner 7 from the picture.", "Show partner 12 in the picture again."]),
    ],
)
def test_showing_partners_the_user_hid(text, instructions):
    partners = [TWO[0], {**TWO[1], "shown": False}]
    name, args = plan(text, partners=partners)
    assert name == "plan_tasks" and [t["instruction"] for t in args["tasks"]] == instructions, args


def test_a_yes_no_question_about_a_place():
    name, args = plan("is the hatchback on the left?", partners=PLACED)
    assert name == "reply" and args["text"].startswith(
        "Car 3 (silver hatchback) is 19 m ahead and 4 m to the left"
    )


def test_an_answer_is_for_the_part_that_asked():
    """'remove the truck and box the suv' -> which truck? -> 'car 3': the suv is boxed, not removed."""
    question = "Which partner do you mean: car 3 (silver truck), car 5 (black truck)?"
    name, args = _answered("remove the truck and box the suv", "car 3", question=question, partners=THREE)
    assert name == "plan_tasks"
    assert [t["instruction"] for t in args["tasks"]] == ["Remove partner 3.", "Box partner 7."], args
    name, args = _answered("hide the truck and make the van blue", "car 5", question=question, partners=THREE)
    assert sorted(t["instruction"] for t in args["tasks"]) == [
        "Hide partner 5 from the picture.",
        "Paint partner 2 blue.",
    ]


@pytest.mark.parametrize(
    ("text", "answer"),
    [
        ("show everything hidden behind buildings, except car 12", "No partner is left after the exception"),
        ("remove the box from car 7", "A partner's box cannot be taken off on its own"),
        (
            "make a video of the sequence with only car 7",
            "The video draws every partner that is in the picture",
        ),
        ("what is car 7's position?", "Car 7 (red suv) is 12 m ahead"),
    ],
)
def test_what_cannot_be_done_as_asked_is_said(text, answer):
    partners = [{**TWO[0], "ego_xy": [12, 0.2]}, TWO[1]]
    name, args = plan(text, partners=partners, hidden={"ids": ["12"], "definition": "x"}, video=True)
    assert name == "reply" and args["text"].startswith(answer), args


def test_hidden_lists_both_meanings():
    partners = [{**TWO[0], "shown": False}, TWO[1]]
    name, args = plan("which cars are hidden?", partners=partners, hidden={"ids": ["12"], "definition": "x"})
    assert (
        args["text"]
        == "1 partner behind a building: car 12 (black van). Taken out of the picture: car 7 (red suv)."
    )
    assert args["about"] == ["12", "7"]


def test_a_move_said_again_in_the_same_command():
    name, args = plan("move car 7 3 m to the left, no, 3 m to the right", partners=TWO)
    assert [t["instruction"] for t in args["tasks"]] == ["Move partner 7 by 0 m ahead and 3 m to the right."]


def test_two_models_for_two_partners():
    name, args = plan("use the milk truck model for the van and the sedan model for the suv", partners=TWO)
    assert [t["instruction"] for t in args["tasks"]] == [
        "Use the 'milk truck' model for partner 12.",
        "Use the 'sedan' model for partner 7.",
    ]


def test_the_one_behind_us_as_an_answer():
    question = "Which partner do you mean: car 4 (black truck), car 6 (silver truck)?"
    name, args = _answered("make the truck red", "the one behind us", question=question, partners=PLACED)
    assert [t["partner_id"] for t in args["tasks"]] == ["6"]


def test_the_brief_s_definition_plans_each_step_once():
    """'...: mark it and box it' asks again for what the definition does: placed, boxed, one model."""
    text = (
        "Partner car 7 is a red SUV at 39.95712, 116.31071, heading 92 degrees, 4.7 by 1.9 by 1.7 metres: "
        "mark it and box it"
    )
    name, args = plan(text, partners=[])
    assert [t["agent"] for t in args["tasks"]] == ["relative_pose", "perspective", "asset_management"], args


def test_a_list_item_no_partner_fits_is_said():
    """'make the van and the black truck yellow' with no black truck: said, not half done."""
    partners = [
        {"id": "1", "category": "van", "color": "green"},
        {"id": "4", "category": "truck", "color": "white"},
    ]
    for text in ("make the van and the black truck yellow", "hide the van and the black truck"):
        name, args = plan(text, partners=partners)
        assert name == "reply" and args["text"].startswith("No partner fits 'the black truck'"), (text, args)


@pytest.mark.parametrize(
    ("text", "answer"),
    [
        (
            "is the van closer than the black truck?",
            "No: car 2 (green van) is 18 m away, car 4 (black truck) 7 m.",
        ),
        ("how far is car 6 from car 2?", "Car 6 (silver truck) and car 2 (green van) are 36 m apart."),
        ("which cars are ahead of me?", "Car 2 (green van); car 3 (silver hatchback); car 4 (black truck)."),
    ],
)
def test_places_compared(text, answer):
    name, args = plan(text, partners=PLACED)
    assert (name, args["text"]) == ("reply", answer)


def test_just_the_partner_the_last_change_was_about():
    name, args = plan("no, just car 3", **AFTER_PAINTING_3, last_change_correctable=True)
    assert (name, args["text"]) == ("reply", "The last change was only about car 3.")


@pytest.mark.parametrize(
    ("text", "instructions"),
    [
        ("hide 12", ["Hide partner 12 from the picture."]),
        (
            "show 12 thru bldg",
            ["Compute the render view of partner 12.", "Show partner 12 through occluders."],
        ),
        ("hide all", ["Hide partner all from the picture."]),
        ("colour all red", ["Paint partner all red."]),
        ("hide car 7, actually no, hide car 12", ["Hide partner 12 from the picture."]),
        ("make the van red rather than blue", ["Paint partner 12 red."]),
        (
            "make the van blue, and actually also hide the suv",
            ["Paint partner 12 blue.", "Hide partner 7 from the picture."],
        ),
        ("box car 7 with length 5 m width 2 m height 1.6 m", ["Box partner 7 with size 5 by 2 by 1.6 m."]),
        ("make car 7 a bit transparent, like half opacity", ["Set the opacity of partner 7 to 0.5."]),
        ("undo pls", None),
    ],
)
def test_terse_and_second_thought_commands(text, instructions):
    name, args = plan(text, partners=TWO, focus="7", hidden={"ids": ["12"], "definition": "x"})
    if instructions is None:
        assert (name, args) == ("undo", {"steps": 1})
        return
    assert name == "plan_tasks" and [t["instruction"] for t in args["tasks"]] == instructions, args


@pytest.mark.parametrize(
    ("text", "answer"),
    [
        ("which camera sees car 7", "Car 7 (red suv) is seen by camera front_left."),
        ("is car 7 in the front right camera", "Car 7 (red suv) is seen by camera front_left."),
        (
            "is car 12 visible",
            "Car 12 (black van) is in view, but behind a building (drawn only when shown through it).",
        ),
        ("whats the closest car", "Car 7 (red suv)."),
    ],
)
def test_camera_and_view_questions(text, answer):
    partners = [
        {**TWO[0], "camera": "front_left", "visible": True, "ego_xy": [5, 1]},
        {**TWO[1], "camera": "rear", "visible": True, "ego_xy": [-20, 0]},
    ]
    name, args = plan(text, partners=partners, hidden={"ids": ["12"], "definition": "x"})
    assert (name, args["text"]) == ("reply", answer)


@pytest.mark.parametrize(
    ("text", "instructions"),
    [
        ("paint 12 yellow", ["Paint partner 12 yellow."]),
        ("make 7 and 12 red", ["Paint partner 7 red.", "Paint partner 12 red."]),
        ("make number 12 green", ["Paint partner 12 green."]),
        ("move 12 2 m forward", ["Move partner 12 by 2 m ahead and 0 m to the left."]),
    ],
)
def test_bare_numbers_name_partners(text, instructions):
    name, args = plan(text, partners=TWO, focus="7")
    assert name == "plan_tasks" and [t["instruction"] for t in args["tasks"]] == instructions, args


def test_it_after_its_partner_was_removed_is_asked_not_guessed():
    last = [{"agent": "relative_pose", "instruction": "Remove partner 4.", "partner_id": "4"}]
    name, args = plan("remove it", partners=TWO, focus="7", last_tasks=last)
    assert name == "reply" and args["text"].startswith("Car 4 was removed in the last change")


def test_a_partner_at_gps_with_no_kind_gets_no_model_task():
    name, args = plan("add a partner at 39.9572, 116.3105", partners=TWO)
    assert [t["agent"] for t in args["tasks"]] == ["relative_pose", "perspective"], args
    name, args = plan("there is a partner at GPS 39.9570,116.3108, it's a red sedan", partners=TWO)
    assert args["tasks"][-1]["instruction"] == "Choose the 3D asset for partner 13 matching 'red sedan'.", (
        args
    )


def test_a_new_command_given_as_the_answer_is_that_command():
    name, args = _answered("make it red", "remove car 12", partners=TWO)
    assert (name, [t["instruction"] for t in args["tasks"]]) == ("plan_tasks", ["Remove partner 12."])


@pytest.mark.parametrize(
    ("text", "instructions"),
    [
        ("hide the 2 trucks", ["Hide partner 3 from the picture.", "Hide partner 5 from the picture."]),
        ("make 3 red and 5 blue", ["Paint partner 3 red.", "Paint partner 5 blue."]),
        ("make car 3 green, sorry, car 5", ["Paint partner 5 green."]),
        ("hide car 3 and car 5, no, just car 5", ["Hide partner 5 from the picture."]),
        ("paint car 3 red, no, car 5 blue", ["Paint partner 5 blue."]),
        ("move car 3 5 m forward, no wait, 3 m", ["Move partner 3 by 3 m ahead and 0 m to the left."]),
    ],
)
def test_counts_and_second_thoughts_about_partners(text, instructions):
    name, args = plan(text, partners=THREE, focus="7")
    assert name == "plan_tasks" and [t["instruction"] for t in args["tasks"]] == instructions, args


@pytest.mark.parametrize("text", ["hide car 5, wait, no", "make 2 copies"])
def test_nothing_for_a_retracted_or_counted_command(text):
    name, args = plan(text, partners=THREE, focus="7")
    assert name == "reply" and "car 2" not in args["text"], args


@pytest.mark.parametrize(
    ("text", "ids", "how"),
    [
        ("turn car 3 around", ["3"], "180 degrees clockwise"),
        ("rotate car 5 by 90 degrees", ["5"], "90 degrees clockwise"),
        ("rotate the van 45 degrees to the left", ["2"], "45 degrees anticlockwise"),
        ("spin car 7 30° counter-clockwise", ["7"], "30 degrees anticlockwise"),
        ("turn it right", ["7"], "90 degrees clockwise"),
        ("car 4 is facing the wrong way", ["4"], "180 degrees clockwise"),
        ("turn cars 3 and 5 round", ["3", "5"], "180 degrees clockwise"),
    ],
)
def test_a_partner_turned_in_place(text, ids, how):
    name, args = plan(text, partners=THREE, focus="7")
    assert name == "plan_tasks", args
    assert [(t["agent"], t["partner_id"], t["instruction"]) for t in args["tasks"]] == [
        ("relative_pose", i, f"Turn partner {i} by {how}.") for i in ids
    ]


def test_turn_with_a_colour_paints_and_a_turn_too_far_is_refused():
    name, args = plan("turn car 5 blue", partners=THREE)
    assert name == "plan_tasks" and [t["instruction"] for t in args["tasks"]] == ["Paint partner 5 blue."]
    name, args = plan("spin car 5 400 degrees", partners=THREE)
    assert name == "reply" and "up to 360" in args["text"]


@pytest.mark.parametrize(
    ("text", "method"),
    [
        ("stitch the sample street with the mesh method", "mesh"),
        ("stitch the street using calibration", "calibrated"),
        ("stitch the street with udis", "svudis"),
        ("stitch the street with the SV-UDIS method", "svudis"),
        ("stitch the street with homographies", "homography"),
        ("stitch the street", "auto"),
    ],
)
def test_the_stitching_method_a_command_names(text, method):
    name, args = plan(text, stitched=False)
    assert name == "plan_tasks"
    instruction = args["tasks"][0]["instruction"]
    assert instruction.endswith(f"with method {method}."), instruction
    assert specialist_call("background_stitching", instruction, {"files": FILES}) == (
        "stitch_surround_view",
        {"rig": "street", "method": method},
    )


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        (
            "3 and 5 see-through",
            [("3", "Show partner 3 through occluders."), ("5", "Show partner 5 through occluders.")],
        ),
        ("turn 3 90 left", [("3", "Turn partner 3 by 90 degrees anticlockwise.")]),
        ("turn car 2 45 deg ccw", [("2", "Turn partner 2 by 45 degrees anticlockwise.")]),
        ("rotate car 2 by -90", [("2", "Turn partner 2 by 90 degrees anticlockwise.")]),
        (
            "paint car 5 white and rotate it 90 degrees",
            [("5", "Turn partner 5 by 90 degrees clockwise."), ("5", "Paint partner 5 white.")],
        ),
        ("turn the silver trucks around", [("3", "Turn partner 3 by 180 degrees clockwise.")]),
        (
            "hide car 5 and car 7 red",
            [("7", "Paint partner 7 red."), ("5", "Hide partner 5 from the picture.")],
        ),
        (
            "car 7 yellow, car 3 black, and hide car 5",
            [
                ("7", "Paint partner 7 yellow."),
                ("3", "Paint partner 3 black."),
                ("5", "Hide partner 5 from the picture."),
            ],
        ),
        (
            "make car 2 match car 5 and car 3 match car 7",
            [("2", "Paint partner 2 black."), ("3", "Paint partner 3 red.")],
        ),
        ("match car 2 to car 7", [("2", "Paint partner 2 red.")]),
        # a colour the same command gives first is the one borrowed (car 7 is red before)
        (
            "make car 7 blue and car 3 match car 7",
            [("7", "Paint partner 7 blue."), ("3", "Paint partner 3 blue.")],
        ),
        (
            "make car 4 yellow, car 3 the same colour as car 4 and car 5 the colour of car 3",
            [(i, f"Paint partner {i} yellow.") for i in ("4", "3", "5")],
        ),
        (
            "make car 3 the same colour as car 7 and car 7 white",
            [("3", "Paint partner 3 red."), ("7", "Paint partner 7 white.")],
        ),
        ("make it blue not red", [("7", "Paint partner 7 blue.")]),
        ("hide all but 2", [(i, f"Hide partner {i} from the picture.") for i in ("3", "5", "7", "4")]),
        (
            "use the milk truck model for all trucks",
            [(i, f"Use the 'milk truck' model for partner {i}.") for i in ("3", "5")],
        ),
        ("move 7 10m fwd", [("7", "Move partner 7 by 10 m ahead and 0 m to the left.")]),
    ],
)
def test_terse_mixed_and_borrowed_wordings_act_on_the_partners_named(text, expected):
    name, args = plan(text, partners=THREE, focus="7")
    assert name == "plan_tasks", args
    found = [(t["partner_id"], t["instruction"]) for t in args["tasks"] if t["agent"] != "view_change"]
    assert sorted(found) == sorted(expected), found


@pytest.mark.parametrize(
    ("text", "answer"),
    [
        ("turn the view around", "No partner fits 'the view'"),
        ("turn car 2 360 degrees", "A full turn leaves car 2 as it is"),
        ("hide 2; frobnicate 4; remove 5", "I did not understand 'frobnicate 4'"),
        ("paint car 7 red; turn car 4 arund; box car 3", "I did not understand 'turn car 4 arund'"),
    ],
)
def test_a_part_that_names_no_partner_or_is_not_understood_changes_nothing(text, answer):
    name, args = plan(text, partners=THREE, focus="7")
    assert name == "reply" and answer in args["text"], args


def test_a_question_about_a_turn_or_a_match_changes_nothing():
    for text in ("car 2 is facing the wrong way?", "does car 4 match car 3?"):
        assert plan(text, partners=THREE, focus="7")[0] == "reply", text


@pytest.mark.parametrize(
    ("text", "ids"),
    [
        ("hide the car ahead", ["2", "4"]),
        ("box the car behind", ["5", "6"]),
        ("hide the car behind us", ["5", "6"]),
    ],
)
def test_the_car_ahead_or_behind_is_picked_by_place(text, ids):
    placed = [{**p, "ego_xy": [18, 0.1] if p["id"] == "2" else p["ego_xy"]} for p in PLACED if p["id"] != "3"]
    name, args = plan(text, partners=placed, focus="4")
    assert name == "ask_user", args
    assert [o.split()[1] for o in args["options"]] == ids


def test_the_car_on_the_left_is_which_car_not_which_way():
    name, args = plan("move the car on the left 2 m forward", partners=PLACED)
    assert [t["instruction"] for t in args["tasks"]] == ["Move partner 3 by 2 m ahead and 0 m to the left."]


def test_where_is_each_car_answers_for_every_partner():
    name, args = plan("where is each car?", partners=PLACED, focus="3")
    assert name == "reply" and args["about"] == ["2", "3", "4", "5", "6"], args


@pytest.mark.parametrize(
    ("last", "text", "expected", "reverts"),
    [
        # the last change did more than paint: the colour goes to "it", the rest stays
        (
            [
                ("asset_management", "Paint partner 3 red."),
                ("foreground_rendering", "Hide partner 5 from the picture."),
            ],
            "I meant blue",
            "3",
            False,
        ),
        # "not red": the last paint job was not red, so the red partner is meant
        ([("asset_management", "Paint partner 3 green.")], "not red, blue", "7", False),
        ([("asset_management", "Paint partner 3 green.")], "not green, blue", "3", True),
    ],
)
def test_which_colour_change_a_bare_colour_corrects(last, text, expected, reverts):
    tasks = [{"agent": a, "instruction": i, "partner_id": i.split()[2]} for a, i in last]
    name, args = plan(text, partners=THREE, focus="3", last_tasks=tasks, last_change_correctable=True)
    assert name == "plan_tasks", args
    assert [t["partner_id"] for t in args["tasks"]] == [expected]
    assert bool(args.get("revert_last")) is reverts


def test_a_partner_whose_box_only_is_in_view_is_said_to_be_partly_in_view():
    partners = [{**THREE[0], "ego_xy": [-13, 0], "visible": True, "centre_seen": False}]
    for text in ("where is car 3?", "is car 3 in view?"):
        name, args = plan(text, partners=partners)
        assert (
            name == "reply" and "partly in view (its box; its centre in no camera's view)" in args["text"]
        ), args


@pytest.mark.parametrize(
    ("partner", "text", "answer"),
    [
        (
            {"heading_deg": 97.3},
            "which way is car 3 facing?",
            "Car 3 (silver truck) faces 97 degrees from north, clockwise.",
        ),
        ({"heading_deg": 277.0}, "what's the heading of car 3?", "faces 277 degrees from north"),
        ({"yaw_deg": 90.0}, "which way does car 3 face?", "faces 90 degrees to the left of our heading"),
        ({"yaw_deg": 0.0}, "which way is car 3 facing?", "faces the way we do"),
        ({"yaw_deg": 180.0}, "which way is car 3 facing?", "faces the opposite way to us"),
        ({"yaw_deg": -180.0}, "which way is car 3 facing?", "faces the opposite way to us"),
        ({"yaw_deg": 270.0}, "which way is car 3 facing?", "faces 90 degrees to the right of our heading"),
    ],
)
def test_which_way_a_partner_faces(partner, text, answer):
    name, args = plan(text, partners=[{**THREE[0], **partner}])
    assert name == "reply" and answer in args["text"], args


def test_the_car_straight_ahead_is_the_one_in_our_lane():
    placed = [{**p, "ego_xy": [18, 0.1] if p["id"] == "2" else p["ego_xy"]} for p in PLACED if p["id"] != "3"]
    name, args = plan("box the car straight ahead", partners=placed, focus="5")
    assert name == "plan_tasks" and [t["partner_id"] for t in args["tasks"]] == ["2"], args


@pytest.mark.parametrize(
    ("text", "ids"),
    [
        ("make cars two and five red", ["2", "5"]),
        ("hide cars two through four", ["2", "3", "4"]),
        ("turn car four around", ["4"]),
        ("set opacity of car 2 to 5", ["2"]),
        ("match car 2 and car 3 to car 4", ["2", "3"]),
        ("use the sedan model for all cars except the trucks", ["7", "2", "4"]),
        ("hide every car behind a building", ["5"]),
    ],
)
def test_which_partners_a_command_is_about(text, ids):
    partners = [*THREE[:2], {**THREE[2]}, THREE[3], {"id": "4", "category": "hatchback", "color": "white"}]
    name, args = plan(text, partners=partners, focus="7", hidden={"ids": ["5"], "definition": "test"})
    assert name == "plan_tasks", args
    assert list(dict.fromkeys(t["partner_id"] for t in args["tasks"])) == ids, args


@pytest.mark.parametrize(
    ("text", "answer"),
    [
        ("hide all but 9", "There is no car 9"),
        ("paint car 7 green; where is car 7?", "Ask 'where is car 7?' on its own"),
    ],
)
def test_what_cannot_be_done_as_asked_changes_nothing(text, answer):
    name, args = plan(text, partners=THREE, focus="7")
    assert name == "reply" and answer in args["text"], args


def test_a_move_with_no_verb_moves_it_and_no_pronoun_after_a_change_to_two_asks():
    name, args = plan("4 m closer", partners=THREE, focus="7")
    assert [t["instruction"] for t in args["tasks"]] == ["Move partner 7 4 m closer."]
    last = [
        {"agent": "asset_management", "instruction": f"Paint partner {i} red.", "partner_id": i} for i in "37"
    ]
    assert plan("hide", partners=THREE, focus="7", last_tasks=last)[0] == "ask_user"
    name, args = plan("hide it", partners=THREE, focus="7", last_tasks=last)
    assert [t["partner_id"] for t in args["tasks"]] == ["7"]


def test_what_partners_are_there_makes_them_every_partner():
    name, args = plan("what partners are there?", partners=THREE)
    assert name == "reply" and args["about"] == ["3", "5", "7", "2", "4"]


def test_a_stitch_without_a_method_uses_the_default():
    name, args = plan("stitch the street without calibration", stitched=False)
    assert args["tasks"][0]["instruction"].endswith("with method auto."), args


@pytest.mark.parametrize(
    ("text", "answer"),
    [
        ("is car 4 the same colour as car 2?", "Yes: both are green."),
        ("does car 3 match car 5?", "No: car 3 (silver truck) is silver, car 5 (black truck) black."),
        ("does the van have the same colour as car 4?", "Yes: both are green."),
    ],
)
def test_whether_two_partners_have_the_same_colour(text, answer):
    partners = [*THREE[:4], {"id": "4", "category": "hatchback", "color": "green"}]
    name, args = plan(text, partners=partners)
    assert name == "reply" and args["text"] == answer, args


HIDDEN_5 = {"ids": ["5"], "definition": "behind a building"}


def _tasks(args: dict) -> list[tuple[str, str]]:
    return [(t["agent"], t["instruction"]) for t in args["tasks"]]


def test_show_the_hidden_car_again_brings_back_the_one_the_user_hid():
    """'hidden ... again' is the partner the user took out of the picture; with none taken out, the
    one a building hides is shown through it, once (the see-through wording planned it twice)."""
    took_out_3 = [{**p, "shown": p["id"] != "3"} for p in THREE]
    name, args = plan("show the hidden car again", partners=took_out_3, hidden=HIDDEN_5)
    assert _tasks(args) == [("foreground_rendering", "Show partner 3 in the picture again.")]
    name, args = plan("show the hidden car again", partners=THREE, hidden=HIDDEN_5)
    assert _tasks(args) == [
        ("view_change", "Compute the render view of partner 5."),
        ("foreground_rendering", "Show partner 5 through occluders."),
    ]
    took_out_3_and_7 = [{**p, "shown": p["id"] not in ("3", "7")} for p in THREE]
    name, args = plan("show the hidden car again", partners=took_out_3_and_7, hidden=HIDDEN_5)
    assert name == "ask_user" and args["options"] == ["car 3 (silver truck)", "car 7 (red suv)"], args
    name, args = _answered("show the hidden car again", "car 7", partners=took_out_3_and_7, hidden=HIDDEN_5)
    assert _tasks(args) == [("foreground_rendering", "Show partner 7 in the picture again.")]
    name, args = plan("bring the hidden cars back", partners=took_out_3_and_7, hidden=HIDDEN_5)
    assert sorted(_tasks(args)) == [
        ("foreground_rendering", "Show partner 3 in the picture again."),
        ("foreground_rendering", "Show partner 7 in the picture again."),
    ]
    # a partner named: the hidden word is the see-through's
    name, args = plan("unhide car 3 and show me the hidden car", partners=took_out_3, hidden=HIDDEN_5)
    assert _tasks(args) == [
        ("foreground_rendering", "Show partner 3 in the picture again."),
        ("view_change", "Compute the render view of partner 5."),
        ("foreground_rendering", "Show partner 5 through occluders."),
    ]


def test_a_task_said_twice_is_planned_once_but_moves_add_up():
    name, args = plan("paint car 3 red and make car 3 red", partners=THREE)
    assert _tasks(args) == [("asset_management", "Paint partner 3 red.")]
    name, args = plan("move car 3 5 m ahead, then move car 3 5 m ahead", partners=THREE)
    assert [a for a, _ in _tasks(args)].count("relative_pose") == 2, args


def test_another_one_is_a_partner_like_the_last_one():
    """'another one 10 m behind': the kind and colour of the partner added last in this command, else
    of the one 'it' is; placed from our car, not from another partner."""
    name, args = plan("add a red bus 30 m ahead and another one 40 m ahead", partners=THREE)
    places = [t["instruction"] for t in args["tasks"] if t["agent"] == "relative_pose"]
    assert places == [
        "Place partner 8 (bus, red) 30 m ahead and 0 m to the left of the ego.",
        "Place partner 9 (bus, red) 40 m ahead and 0 m to the left of the ego.",
    ]
    for text in ("add another one 10 m behind", "another one 10 m behind", "add one more 10 m behind"):
        name, args = plan(text, partners=THREE, focus="7")
        place = [t["instruction"] for t in args["tasks"] if t["agent"] == "relative_pose"]
        assert place == ["Place partner 8 (suv, red) 10 m behind and 0 m to the left of the ego."], text
    name, args = plan("add another one 10 m behind", partners=THREE)
    assert name == "reply" and args["text"].startswith("Another what?"), args
    for text in ("another one 10 m behind it", "add a van 5 m ahead of it"):
        name, args = plan(text, partners=THREE, focus="7")
        assert name == "reply" and "not relative to another partner" in args["text"], (text, args)


@pytest.mark.parametrize(
    ("text", "metres"),
    [
        ("add a blue sedan 1,200 m ahead", "add a blue sedan 1200 m ahead"),
        ("add a white sedan 2,5 m to the left", "add a white sedan 2.5 m to the left"),
        ("add a red sedan 1e5 m ahead", "add a red sedan 100000 m ahead"),
        ("a van 0.5 km ahead", "a van 500 m ahead"),
        ("move it 50 cm left", "move it 0.5 m left"),
        ("hide cars 1,2,3", "hide cars 1,2,3"),  # ids, not a number
    ],
)
def test_lengths_with_separators_exponents_and_metric_units_are_metres(text, metres):
    assert metric_distances(text) == metres


def test_a_number_with_a_comma_is_no_partner_id_and_an_existing_id_is_not_added_again():
    """'1,200 m ahead' moved car 1 to 200 m; 'add car 3, a red sedan, ...' overwrote car 3."""
    name, args = plan("add a blue sedan 1,000 m ahead", partners=THREE)
    assert _tasks(args) == [
        ("relative_pose", "Place partner 8 (sedan, blue) 1000 m ahead and 0 m to the left of the ego."),
        ("perspective", "Box partner 8."),
        ("asset_management", "Choose the 3D asset for partner 8 matching 'blue sedan'."),
    ]
    name, args = plan("add car 3, a red sedan, 10 m ahead", partners=THREE)
    assert name == "reply" and args["text"].startswith("Car 3 (silver truck) already exists"), args
    name, args = plan("put car 3 10 m ahead", partners=THREE)  # a move, as before
    assert name == "plan_tasks" and args["tasks"][0]["agent"] == "relative_pose", args


@pytest.mark.parametrize(
    "text",
    [
        "which cars are within 10 m?",
        "which is nearer, car 3 or car 7?",
        "which cars does the left camera see?",
    ],
)
def test_a_question_it_cannot_answer_says_so_before_the_partner_list(text):
    """These were answered with the list of partners as if it were the answer."""
    name, args = plan(text, partners=THREE)
    assert name == "reply" and args["text"].startswith("I cannot answer that exactly. What I know: "), args


def test_a_question_about_an_unknown_partner_says_there_is_none():
    name, args = plan("what size is car 14?", partners=THREE)
    assert name == "reply" and args["text"] == "There is no car 14 in the scene (partners: 3, 5, 7, 2, 4).", (
        args
    )


def test_a_partner_added_in_the_command_can_be_turned_in_it():
    """'add a red sedan 10 m to the left and turn it around' said 'There is no car 8'."""
    name, args = plan("add a red sedan 10 m to the left and turn it around", partners=THREE)
    relative = [t["instruction"] for t in args["tasks"] if t["agent"] == "relative_pose"]
    assert relative == [
        "Place partner 8 (sedan, red) 0 m ahead and 10 m to the left of the ego.",
        "Turn partner 8 by 180 degrees clockwise.",
    ], args


def test_the_camera_of_a_partner_behind_a_building_says_so():
    partners = [{**THREE[1], "camera": "rear_right"}]
    name, args = plan("which camera sees car 5?", partners=partners, hidden={"ids": ["5"], "definition": "x"})
    assert args["text"] == "Car 5 (black truck) is in camera rear_right's view, behind a building.", args


@pytest.mark.parametrize(
    ("text", "heading"),
    [
        ("facing 277 degrees", 277),
        ("oriented at 120 deg", 120),
        ("bearing 200", 200),
        ("pointing south-west", 225),
        ("car 3 facing 5 m ahead", None),  # a distance, no heading
    ],
)
def test_headings_in_other_words(text, heading):
    from chatstitch.graph.rules_model import heading_from

    assert heading_from(text) == heading


def test_a_partner_said_again_with_its_number_is_changed_not_refused():
    name, args = plan("car 3 is a new blue bus 15 m behind us", partners=THREE)
    assert name == "plan_tasks", args
    assert (
        args["tasks"][0]["instruction"]
        == "Place partner 3 (bus, blue) 15 m behind and 0 m to the left of the ego."
    )


@pytest.mark.parametrize("text", ["set its opacity to 0", "make it 100% transparent", "transparency 100%"])
def test_opacity_zero_is_the_least_there_is(text):
    """'set its opacity to 0' got the tool's raw validation error (opacity >= 0.05)."""
    name, args = plan(text, partners=THREE, focus="7")
    assert _tasks(args) == [("foreground_rendering", "Set the opacity of partner 7 to 0.05.")], args


def test_two_partners_defined_by_gps_in_one_sentence_are_both_placed():
    """'car 10 is a white van at ..., and car 11 is a red bus at ...' placed car 10 only."""
    for text in (
        "car 10 is a white van at 39.95712, 116.31071, and car 11 is a red bus at 39.95702, 116.31081",
        "car 10 at 39.95712, 116.31071 and car 11 at 39.95702, 116.31081",
    ):
        name, args = plan(text, partners=THREE)
        placed = [t["instruction"] for t in args["tasks"] if t["agent"] == "relative_pose"]
        assert name == "plan_tasks" and len(placed) == 2, (text, args)
        assert "partner 10" in placed[0] and "39.95712, 116.31071" in placed[0], placed
        assert "partner 11" in placed[1] and "39.95702, 116.31081" in placed[1], placed


@pytest.mark.parametrize(
    ("text", "ident", "description"),
    [
        ("car 8: lat 39.95722 lon 116.31071, a yellow taxi heading 90", "8", "yellow taxi"),
        ("a white van, car 12, sits at 39.95732, 116.31071", "12", "white van"),
    ],
)
def test_a_gps_partner_s_kind_said_apart_from_its_number(text, ident, description):
    """The words after 'car 8:' ('lat') or the verb ('sits') were taken as the kind: the asset
    agent then failed the whole turn."""
    name, args = plan(text, partners=THREE)
    assert name == "plan_tasks", args
    assert (
        "asset_management",
        f"Choose the 3D asset for partner {ident} matching '{description}'.",
    ) in _tasks(args)


@pytest.mark.parametrize(
    ("text", "words"),
    [
        (
            "add a yellow taxi 20 m ahead, heading 90",
            "20 m ahead and 0 m to the left of the ego with heading 90 degrees.",
        ),
        ("add a black van 15 m behind facing us", "15 m behind and 0 m to the left of the ego, facing us."),
        (
            "add a white bus 30 m ahead, oncoming",
            "30 m ahead and 0 m to the left of the ego, facing the opposite way to us.",
        ),
        ("add a blue sedan 30 m ahead, 5 to the right", "30 m ahead and 5 m to the right of the ego."),
    ],
)
def test_an_offset_placement_keeps_its_heading_and_a_side_said_without_its_unit(text, words):
    """The heading of an offset placement, 'facing us', and '5 to the right' were dropped silently."""
    name, args = plan(text, partners=THREE)
    assert name == "plan_tasks", args
    assert args["tasks"][0]["instruction"].endswith(words), args["tasks"][0]


def test_a_side_without_how_far_is_asked_not_dropped():
    name, args = plan("add a green suv 25 m ahead on the left", partners=THREE)
    assert name == "ask_user" and args["question"].startswith("How far to the left?"), args


@pytest.mark.parametrize(
    ("text", "ids", "how"),
    [
        ("turn car 4 to face north", ["4"], "to heading 0 degrees"),
        ("car 4 faces 400 degrees", ["4"], "to heading 40 degrees"),
        ("set car 3's heading to -90", ["3"], "to heading 270 degrees"),
        ("make the green van face us", ["2"], "to face us"),
        ("car 5 should face away from us", ["5"], "to face away from us"),
    ],
)
def test_a_partner_turned_to_a_heading_or_towards_us(text, ids, how):
    name, args = plan(text, partners=THREE, focus="7")
    assert name == "plan_tasks", args
    assert _tasks(args) == [("relative_pose", f"Turn partner {i} {how}.") for i in ids]


@pytest.mark.parametrize(
    ("instruction", "tool", "args"),
    [
        ("Turn partner 4 to heading 40 degrees.", "turn_partner", {"partner_id": "4", "heading_deg": 40}),
        ("Turn partner 4 to face us.", "turn_partner", {"partner_id": "4", "facing": "ego"}),
        ("Turn partner 4 to face away from us.", "turn_partner", {"partner_id": "4", "facing": "away"}),
        (
            "Place partner 6 (bus, white) 30 m ahead of the ego, facing the opposite way to us.",
            "place_partner_relative",
            {"partner_id": "6", "ahead_m": 30, "yaw_deg": 180, "category": "bus", "colour": "white"},
        ),
        (
            "Place partner 6 (sedan, yellow) 20 m ahead of the ego with heading 90 degrees.",
            "place_partner_relative",
            {"partner_id": "6", "ahead_m": 20, "heading_deg": 90, "category": "sedan", "colour": "yellow"},
        ),
        (
            "Place partner 12 (suv, red) at GPS 39.95742, 116.31071, facing us.",
            "place_partner_gps",
            {"partner_id": "12", "lat": 39.95742, "lon": 116.31071, "facing": "ego", "category": "suv"},
        ),
    ],
)
def test_orientations_reach_the_pose_tools(instruction, tool, args):
    name, actual = specialist_call("relative_pose", instruction, {"files": FILES})
    assert name == tool and {k: actual.get(k) for k in args} == args, actual


def test_headings_are_read_modulo_a_full_turn():
    from chatstitch.graph.rules_model import heading_from

    assert (heading_from("heading 400"), heading_from("heading -90"), heading_from("heading 360")) == (
        40,
        270,
        0,
    )


def test_show_it_again_when_it_is_in_the_picture_is_the_one_taken_out():
    """'hide car 3', 'make car 7 red', 'show it again': car 7 was 'already that way'; it is car 3."""
    took_out_3 = [{**p, "shown": p["id"] != "3"} for p in THREE]
    name, args = plan("show it again", partners=took_out_3, focus="7")
    assert _tasks(args) == [("foreground_rendering", "Show partner 3 in the picture again.")], args
    took_out_two = [{**p, "shown": p["id"] not in ("3", "4")} for p in THREE]
    name, args = plan("bring it back", partners=took_out_two, focus="7")
    assert name == "ask_user" and args["options"] == ["car 3 (silver truck)", "car 4 (white hatchback)"], args
    hid_4_last = [
        {
            "agent": "foreground_rendering",
            "instruction": "Hide partner 4 from the picture.",
            "partner_id": "4",
        }
    ]
    name, args = plan("show them again", partners=took_out_two, focus="4", last_tasks=hid_4_last)
    assert [t["partner_id"] for t in args["tasks"]] == ["3", "4"], args


def _painted_red(*ids: str) -> list[dict]:
    return [
        {"agent": "asset_management", "instruction": f"Paint partner {i} red.", "partner_id": i} for i in ids
    ]


def test_undo_both_after_a_change_to_two_partners_takes_back_that_change():
    after_two = plan(
        "undo both", partners=THREE, last_change_correctable=True, last_tasks=_painted_red("3", "7")
    )
    assert after_two == ("undo", {"steps": 1})
    after_one = plan("undo both", partners=THREE, last_change_correctable=True, last_tasks=_painted_red("3"))
    assert after_one == ("undo", {"steps": 2})


def test_the_hidden_one_is_asked_when_one_is_taken_out_and_another_behind_a_building():
    took_out_3 = [{**p, "shown": p["id"] != "3"} for p in THREE]
    name, args = plan("paint the hidden one red", partners=took_out_3, hidden=HIDDEN_5)
    assert name == "ask_user" and args["options"] == ["car 3 (silver truck)", "car 5 (black truck)"], args
    name, args = plan("paint the car hidden behind the building red", partners=took_out_3, hidden=HIDDEN_5)
    assert _tasks(args) == [("asset_management", "Paint partner 5 red.")], args


def test_partners_described_by_how_they_are_drawn():
    """'hide the see-through ones' showed them through the buildings (again) instead of hiding them."""
    through = [{**p, "see_through": p["id"] in ("5", "7")} for p in THREE]
    name, args = plan("hide the see-through ones", partners=through)
    assert _tasks(args) == [
        ("foreground_rendering", "Hide partner 5 from the picture."),
        ("foreground_rendering", "Hide partner 7 from the picture."),
    ], args
    faded = [{**p, "opacity": 0.6 if p["id"] == "2" else 1.0} for p in THREE]
    assert _tasks(plan("paint the transparent ones yellow", partners=faded)[1]) == [
        ("asset_management", "Paint partner 2 yellow.")
    ]
    name, args = plan("hide the see-through ones", partners=THREE)
    assert name == "reply" and args["text"].startswith("No partner is shown through the buildings now"), args


def test_closer_by_a_distance():
    assert _tasks(plan("move car 2 closer by 3 m", partners=THREE)[1]) == [
        ("relative_pose", "Move partner 2 3 m closer.")
    ]
    assert _tasks(plan("push car 2 further away by 2 metres", partners=THREE)[1]) == [
        ("relative_pose", "Move partner 2 2 m further away.")
    ]


@pytest.mark.parametrize(
    ("text", "kept"),
    [("not car 3", "7"), ("except the suv", "3"), ("no, not the silver truck", "7"), ("but not car 7", "3")],
)
def test_a_partner_left_out_of_the_last_change_to_several(text, kept):
    """'make the trucks red', 'not car 4' asked which partner was meant; 'except the suv' was not
    understood. Now the last change again without that partner, in its place."""
    name, args = plan(text, partners=THREE, last_change_correctable=True, last_tasks=_painted_red("3", "7"))
    assert (name, args.get("revert_last")) == ("plan_tasks", True), args
    assert _tasks(args) == [("asset_management", f"Paint partner {kept} red.")]


def test_leaving_out_every_partner_or_one_not_in_the_change_changes_nothing():
    last = {"partners": THREE, "last_change_correctable": True, "last_tasks": _painted_red("3", "7")}
    name, args = plan("not car 3 and car 7", **last)
    assert name == "reply" and args["text"].startswith("That leaves nothing of the last change"), args
    assert plan("not car 5", **last) == (
        "reply",
        {"text": "The last change was not about car 5. Nothing was changed."},
    )


@pytest.mark.parametrize(
    "text",
    [
        "no, car 3 should be orange",
        "no, make car 3 orange",
        "no, car 3 orange",
        "no, car 3 should be orange instead",
    ],
)
def test_a_correction_about_one_partner_of_a_change_to_two_keeps_the_other(text):
    """After 'make car 3 and car 7 red', 'no, car 3 should be orange' was refused ('say which one'),
    and 'no, make car 3 orange' took car 7's red back too."""
    name, args = plan(text, partners=THREE, last_change_correctable=True, last_tasks=_painted_red("3", "7"))
    assert args.get("revert_last") is True, args
    assert sorted(_tasks(args)) == [
        ("asset_management", "Paint partner 3 orange."),
        ("asset_management", "Paint partner 7 red."),
    ]
    just = plan(
        "no, just make car 3 orange",
        partners=THREE,
        last_change_correctable=True,
        last_tasks=_painted_red("3", "7"),
    )
    assert _tasks(just[1]) == [("asset_management", "Paint partner 3 orange.")]


def test_the_default_model_is_the_model_of_the_partner_s_own_kind():
    name, args = plan("use the default model again", partners=THREE, focus="3")
    assert _tasks(args) == [("asset_management", "Use the 'truck' model for partner 3.")], args


@pytest.mark.parametrize(
    "text", ["how transparent is car 7?", "what is car 7's opacity?", "what's the opacity of the suv?"]
)
def test_how_transparent_a_partner_is(text):
    faded = [{**p, "opacity": 0.8 if p["id"] == "7" else 1.0} for p in THREE]
    assert plan(text, partners=faded) == (
        "reply",
        {
            "text": "Car 7 (red suv) has opacity 0.80 (20% transparent); it shows when it is drawn "
            "through the buildings.",
            "about": ["7"],
        },
    )


def test_what_the_last_change_was():
    said = "car 7 (red suv): opacity 1.00 -> 0.80"
    assert plan("what did you just do?", partners=THREE, last_change=said, last_change_correctable=True) == (
        "reply",
        {"text": f"The last change: {said}."},
    )
    name, args = plan(
        "what was the last change?", partners=THREE, last_change=said, last_change_correctable=False
    )
    assert args["text"].startswith("The last step was an undo or redo"), args
    assert plan("what did you change?", partners=THREE) == (
        "reply",
        {"text": "Nothing has been changed yet in this session."},
    )


FACED = [  # car 3 by its heading from north; the others by their yaw: facing back at us from (10, 5)
    {
        **p,
        "ego_xy": [10.0, 5.0],
        "heading_deg": 90.0 if p["id"] == "3" else None,
        "yaw_deg": None if p["id"] == "3" else 180.0,
    }
    for p in THREE
]


@pytest.mark.parametrize(
    ("text", "answer"),
    [
        ("does car 3 face north?", "No: car 3 (silver truck) faces 90 degrees from north, clockwise."),
        ("is car 3 facing east?", "Yes: car 3 (silver truck) faces 90 degrees from north, clockwise."),
        ("is car 7 facing us?", "Yes: car 7 (red suv) faces the opposite way to us, towards us."),
        ("car 5 is facing us, right?", "Yes: car 5 (black truck) faces the opposite way to us, towards us."),
        ("what direction is car 3 facing?", "Car 3 (silver truck) faces 90 degrees from north, clockwise."),
        ("what's car 3's heading?", "Car 3 (silver truck) faces 90 degrees from north, clockwise."),
        ("where is car 3 heading?", "Car 3 (silver truck) faces 90 degrees from north, clockwise."),
        ("how is car 3 oriented?", "Car 3 (silver truck) faces 90 degrees from north, clockwise."),
    ],
)
def test_a_question_about_which_way_a_partner_faces_turns_nothing(text, answer):
    """'does car 1 face north?' turned car 1 north; 'is car 4 facing us?' said it was 'not hidden'."""
    name, args = plan(text, partners=FACED, focus="7")
    assert (name, args["text"]) == ("reply", answer), args


@pytest.mark.parametrize(
    ("text", "turns"),
    [
        (
            "turn car 3 to face us and car 4 to face north",
            ["Turn partner 3 to face us.", "Turn partner 4 to heading 0 degrees."],
        ),
        (
            "car 3 faces north and car 5 faces south",
            ["Turn partner 3 to heading 0 degrees.", "Turn partner 5 to heading 180 degrees."],
        ),
        (
            "turn car 3 around and car 4 to face west",
            ["Turn partner 3 by 180 degrees clockwise.", "Turn partner 4 to heading 270 degrees."],
        ),
        (
            "turn car 2 90 degrees left and car 4 90 degrees right",
            ["Turn partner 2 by 90 degrees anticlockwise.", "Turn partner 4 by 90 degrees clockwise."],
        ),
        ("turn car 4 to face north-north-east", ["Turn partner 4 to heading 22.5 degrees."]),
        ("turn car 4 to face 45 degrees west of north", ["Turn partner 4 to heading 315 degrees."]),
        ("turn car 2 to face 30 degrees to our left", ["Turn partner 2 to face 30 degrees to our left."]),
        ("turn car 4 to face north, no, east", ["Turn partner 4 to heading 90 degrees."]),
        ("turn car 3 to the north", ["Turn partner 3 to heading 0 degrees."]),
        ("point car 3 east", ["Turn partner 3 to heading 90 degrees."]),
        ("rotate car 4 to 90 degrees", ["Turn partner 4 to heading 90 degrees."]),
        ("face it away from us", ["Turn partner 7 to face away from us."]),
        ("point the green van towards us", ["Turn partner 2 to face us."]),
        ("make car 5 face the same way as us", ["Turn partner 5 to face the same way as us."]),
        ("car 2 is oncoming", ["Turn partner 2 to face the opposite way to us."]),
    ],
)
def test_turns_to_a_way_in_other_words(text, turns):
    name, args = plan(text, partners=THREE, focus="7")
    assert name == "plan_tasks" and [t["instruction"] for t in args["tasks"]] == turns, args


def test_a_turn_to_face_a_place_is_refused_not_misread():
    name, args = plan("turn car 4 to face the building", partners=THREE)
    assert name == "reply" and "not to face a place" in args["text"], args


@pytest.mark.parametrize(
    "text",
    [
        "add a car heading 20 m ahead",
        "add a bus 30 m ahead heading 100m",
        "add a van 15 m behind us, heading 9 m",
    ],
)
def test_a_length_is_no_heading(text):
    """'heading 20 m ahead' was read as heading 2 (the number split before its unit)."""
    from chatstitch.graph.rules_model import heading_from

    assert heading_from(text) is None


@pytest.mark.parametrize(
    ("text", "description"),
    [
        ("put a van 10 m behind us, 2 m right, silver", "silver van"),
        ("add a sedan 12 m behind in red", "red sedan"),
        ("add a suv 8 m behind facing us, dark grey", "dark grey suv"),
        ("add one 20 m ahead and 4 m left, a yellow truck", "yellow truck"),
    ],
)
def test_a_new_partner_s_colour_or_kind_said_after_its_place(text, description):
    """The colour after the place was dropped; 'add one ..., a yellow truck' failed at the asset agent."""
    name, args = plan(text, partners=THREE)
    assert ("asset_management", f"Choose the 3D asset for partner 8 matching '{description}'.") in _tasks(
        args
    )


STEP_7 = [
    {
        "agent": "foreground_rendering",
        "instruction": "Make partner 7 more transparent by 0.2.",
        "partner_id": "7",
    }
]


@pytest.mark.parametrize("text", ["again", "do it again", "once more", "even more", "a bit more please"])
def test_again_repeats_a_step(text):
    name, args = plan(text, partners=THREE, focus="7", last_tasks=STEP_7, last_change_correctable=True)
    assert _tasks(args) == [("foreground_rendering", "Make partner 7 more transparent by 0.2.")], args
    assert "revert_last" not in args


def test_again_after_a_change_to_a_value_or_an_undo_changes_nothing():
    name, args = plan(
        "again", partners=THREE, focus="7", last_tasks=_painted_red("7"), last_change_correctable=True
    )
    assert name == "reply" and args["text"].startswith("Doing the last change again would change nothing"), (
        args
    )
    name, args = plan("again", partners=THREE, focus="7", last_tasks=STEP_7, last_change_correctable=False)
    assert name == "reply" and args["text"].startswith("The last step was an undo or redo"), args


def test_do_the_same_to_another_partner():
    name, args = plan("do the same to car 3", partners=THREE, last_tasks=STEP_7, last_change_correctable=True)
    assert _tasks(args) == [("foreground_rendering", "Make partner 3 more transparent by 0.2.")], args


@pytest.mark.parametrize(
    ("text", "instruction"),
    [
        (
            "add a sedan 10 m ahead facing 90 degrees to our right",
            "Place partner 8 (sedan) 10 m ahead and 0 m to the left of the ego, facing 90 degrees to our "
            "right.",
        ),
        (
            "add a white suv 15 ahead and 3 left",
            "Place partner 8 (suv, white) 15 m ahead and 3 m to the left of the ego.",
        ),
    ],
)
def test_a_facing_s_side_is_no_place_and_plain_numbers_before_a_way_are_metres(text, instruction):
    name, args = plan(text, partners=THREE)
    assert args["tasks"][0]["instruction"] == instruction, args


@pytest.mark.parametrize(
    "text", ["add a red car just behind us", "add a white car in front of us", "add a blue sedan on the left"]
)
def test_a_new_partner_without_how_far_is_asked_how_far(text):
    name, args = plan(text, partners=THREE)
    assert name == "ask_user" and args["question"].startswith("How far, and which way?"), args


def test_the_colour_of_the_hidden_one():
    assert plan("what colour is the hidden one?", partners=THREE, hidden=HIDDEN_5) == (
        "reply",
        {"text": "Car 5 (black truck) is black.", "about": ["5"]},
    )


def test_which_are_hidden_keeps_the_two_meanings_apart():
    """A partner behind a building that the user also took out of the picture was listed twice, once
    as 'hidden from the picture' under 'hidden partner'."""
    both = [{**p, "shown": p["id"] != "5"} for p in THREE]
    name, args = plan("which cars are hidden?", partners=both, hidden=HIDDEN_5)
    assert args["text"] == (
        "1 partner behind a building: car 5 (black truck). Taken out of the picture: car 5 (black truck), "
        "also behind a building."
    ), args


def test_both_when_the_last_change_was_to_one_partner_asks_which():
    """'make both red' after a change to car 7 alone painted car 7 only."""
    name, args = plan(
        "make both red", partners=THREE, focus="7", last_tasks=_painted_red("7"), last_change_correctable=True
    )
    assert name == "ask_user" and len(args["options"]) == len(THREE), args
    name, args = _answered(
        "make both red",
        "car 2 and car 4",
        partners=THREE,
        focus="7",
        last_tasks=_painted_red("7"),
        last_change_correctable=True,
    )
    assert _tasks(args) == [
        ("asset_management", "Paint partner 2 red."),
        ("asset_management", "Paint partner 4 red."),
    ]


@pytest.mark.parametrize(
    "text",
    [
        "tell me if car 5 is oncoming",
        "car 3 faces north?",
        "I wonder whether car 2 is facing us",
        "check if car 3 faces north",
    ],
)
def test_a_question_about_a_way_in_other_words_turns_nothing(text):
    name, args = plan(text, partners=FACED, focus="7")
    assert name == "reply" and args["text"].startswith(("Yes: ", "No: ")), args


def test_a_request_with_a_question_mark_is_still_a_request():
    name, args = plan("can you make car 3 face west?", partners=FACED)
    assert _tasks(args) == [("relative_pose", "Turn partner 3 to heading 270 degrees.")], args


@pytest.mark.parametrize(
    ("text", "answer"),
    [
        ("which partners face east?", "Car 3 (silver truck)."),
        (
            "how many partners are facing us?",
            "4 of the 5 partners: car 5 (black truck); car 7 (red suv); car 2 (green van); car 4 (white "
            "hatchback).",
        ),
    ],
)
def test_which_partners_face_a_way(text, answer):
    name, args = plan(text, partners=FACED)
    assert args["text"] == answer, args


@pytest.mark.parametrize(
    ("text", "turns"),
    [
        ("make car 3 face the other way", ["Turn partner 3 by 180 degrees clockwise."]),
        ("face car 4 west", ["Turn partner 4 to heading 270 degrees."]),
        ("turn car 4 a bit to the left", ["Turn partner 4 by 15 degrees anticlockwise."]),
    ],
)
def test_turns_found_in_the_second_round(text, turns):
    name, args = plan(text, partners=THREE, focus="7")
    assert [t["instruction"] for t in args["tasks"]] == turns, args


def test_the_same_way_as_another_partner_is_a_turn_of_the_one_named_first():
    name, args = plan("turn the van so it faces the same way as car 3", partners=THREE)
    assert [t["instruction"] for t in args["tasks"]] == ["Turn partner 2 the same way as partner 3."], args


def test_the_same_to_several_partners_and_a_partner_left_out_of_a_change_to_all():
    name, args = plan(
        "do the same to car 4 and car 5", partners=THREE, last_tasks=STEP_7, last_change_correctable=True
    )
    assert [t["partner_id"] for t in args["tasks"]] == ["4", "5"], args
    to_all = [{"agent": "asset_management", "instruction": "Paint partner all blue.", "partner_id": "all"}]
    name, args = plan("except the suv", partners=THREE, last_tasks=to_all, last_change_correctable=True)
    assert args.get("revert_last") and [t["partner_id"] for t in args["tasks"]] == ["3", "5", "2", "4"], args


def test_two_kinds_at_one_place_are_refused_not_merged():
    """'add a red suv and a blue van 20 m behind us' added one partner, described 'red suv and add a
    blue van'."""
    name, args = plan("add a red suv and a blue van 20 m behind us", partners=THREE)
    assert name == "reply" and args["text"].startswith("I add one partner at a time"), args


def test_what_the_last_step_was_after_an_undo():
    name, args = plan(
        "what did you just do?", partners=THREE, last_change="car 1 is now red", last_change_correctable=False
    )
    assert args["text"].startswith("The last step was an undo or redo"), args
    step = "undid the last change (car 1 is now red); now car 1 is green again"
    name, args = plan("what did you just do?", partners=THREE, last_step=step)
    assert args["text"] == f"The last step: I {step}."


@pytest.mark.parametrize(
    ("text", "task"),
    [
        ("rotate car 4 ninety degrees right", ("relative_pose", "Turn partner 4 by 90 degrees clockwise.")),
        (
            "turn car 4 forty five degrees to the left",
            ("relative_pose", "Turn partner 4 by 45 degrees anticlockwise."),
        ),
        (
            "turn car 4 a hundred and eighty degrees",
            ("relative_pose", "Turn partner 4 by 180 degrees clockwise."),
        ),
        (
            "set car 7 opacity to fifty percent",
            ("foreground_rendering", "Set the opacity of partner 7 to 0.5."),
        ),
    ],
)
def test_angles_and_shares_in_words(text, task):
    """'rotate car 4 ninety degrees right' was not understood (distances in words were)."""
    assert _tasks(plan(text, partners=THREE, focus="7")[1]) == [task]


@pytest.mark.parametrize(
    ("command", "answer", "instruction"),
    [
        (
            "add a white sedan ahead",
            "20 m",
            "Place partner 8 (sedan, white) 20 m ahead and 0 m to the left of the ego.",
        ),
        ("add a red car just behind us", "ten metres", " 10 m behind and 0 m to the left"),
        ("add a white sedan", "30 m ahead, 5 to the right", " 30 m ahead and 5 m to the right"),
        ("add a green suv 25 m ahead on the left", "3 m", " 25 m ahead and 3 m to the left"),
        ("add a blue sedan on the left", "about 5", " 0 m ahead and 5 m to the left"),
        ("add a white sedan", "39.95712, 116.31071", "at GPS 39.95712, 116.31071"),
        ("add a black suv ahead", "fifteen", " 15 m ahead and 0 m to the left"),
        ("add a blue van", "in front of us, 25 meters", " 25 m ahead and 0 m to the left"),
        ("move car 3", "2 m to the left", "Move partner 3 by 0 m ahead and 2 m to the left."),
        ("move the van backwards", "2 m", "Move partner 2 by 2 m behind and 0 m to the left."),
    ],
)
def test_a_place_asked_for_is_completed_by_the_answer(command, answer, instruction):
    """'add a white sedan ahead' asked how far; the answer '20 m' was then 'not understood'."""
    name, question = plan(command, partners=THREE)
    assert name == "ask_user" and question["options"] == [], question
    name, args = _answered(command, answer, question=question["question"], partners=THREE)
    assert name == "plan_tasks", args
    assert instruction in args["tasks"][0]["instruction"], args["tasks"][0]


@pytest.mark.parametrize(
    ("answer", "words"),
    [
        ("hmm", "I still do not know how far and which way from 'hmm'"),
        ("never mind", "OK, nothing was changed."),
    ],
)
def test_an_answer_that_says_no_place_changes_nothing_and_does_not_ask_again(answer, words):
    command = "add a red car next to us"
    name, question = plan(command, partners=THREE)
    name, args = _answered(command, answer, question=question["question"], partners=THREE)
    assert name == "reply" and args["text"].startswith(words), args
    # next to us: a distance alone names no side
    name, args = _answered(command, "2 m", question=question["question"], partners=THREE)
    assert name == "reply" and args["text"].startswith("I still do not know"), args


@pytest.mark.parametrize(
    ("command", "answer", "named"),
    [  # an answer that names a partner is a command of its own: the asking command is dropped
        ("add a white sedan ahead", "car 3 is 25 m ahead", "3"),
        ("move car 3", "car 2 should be 5 m back", "2"),
        ("move car 3", "move car 2 5 m back", "2"),
    ],
)
def test_an_answer_naming_a_partner_is_planned_on_its_own(command, answer, named):
    """'add a white sedan ahead' -> how far? -> 'car 3 is 25 m ahead' made car 3 a white sedan;
    'move car 3' -> 'car 2 should be 5 m back' moved car 3 as well."""
    _, question = plan(command, partners=THREE)
    name, args = _answered(command, answer, question=question["question"], partners=THREE)
    alone = plan(answer, partners=THREE)
    if not alone[1].get("text", "").startswith("I did not understand"):
        assert (name, args) == alone, (args, alone)  # as if typed on its own
    assert all(t["partner_id"] == named for t in args.get("tasks", [])), args
    assert "sedan" not in str(args.get("tasks")), args


def test_a_question_or_undo_asked_back_instead_of_a_place_is_done():
    question = plan("add a white sedan ahead", partners=THREE)[1]["question"]
    name, args = _answered("add a white sedan ahead", "where is car 3?", question=question, partners=THREE)
    assert name == "reply" and args["text"].startswith("Car 3"), args
    # "undo" for an answer most likely calls the command off: it does not take back an older change
    name, args = _answered("add a white sedan ahead", "undo", question=question, partners=THREE)
    assert name == "reply" and args["text"] == (
        "OK, I dropped 'add a white sedan ahead'; nothing was changed. Say 'undo' again to take back the "
        "last change."
    ), args


def test_a_side_alone_for_a_way_ahead_is_not_enough_and_it_stays_the_partner_asked_about():
    """'add a white sedan ahead' -> '3 m to the right' dropped 'ahead' (the car was put beside us)."""
    question = plan("add a white sedan ahead", partners=THREE)[1]["question"]
    name, args = _answered("add a white sedan ahead", "3 m to the right", question=question, partners=THREE)
    assert name == "reply" and args["text"].startswith("I still do not know"), args
    question = plan("move car 4", partners=THREE)[1]["question"]
    name, args = _answered("move car 4", "nonsense words", question=question, partners=THREE)
    assert name == "reply" and args.get("about") == ["4"], args  # 'it' is car 4 next


@pytest.mark.parametrize(
    ("text", "ids"),
    [
        ("delete all trucks", ["3", "5"]),
        ("remove all vans", ["2"]),
        ("hide all suvs", ["7"]),
        ("hide all lorries", ["3", "5"]),
        ("remove all hatchbaks", ["4"]),  # a typo of a kind is that kind too
        ("use the sedan model for all vans", ["2"]),
    ],
)
def test_all_of_a_kind_is_that_kind_not_every_partner(text, ids):
    """'delete all trucks' removed all five partners ('remove all the trucks' did not)."""
    name, args = plan(text, partners=THREE)
    assert [t["partner_id"] for t in args["tasks"]] == ids, args


def test_all_of_a_kind_that_is_not_there_changes_nothing():
    for text in ["remove all sedans", "hide all buses"]:
        name, args = plan(text, partners=THREE)
        assert name == "reply" and args["text"].startswith("No partner fits"), args


@pytest.mark.parametrize(
    ("text", "instruction"),
    [
        ("move car 4 3 m towards us", "Move partner 4 3 m closer."),
        ("move car 4 3 m away from us", "Move partner 4 3 m further away."),
        ("move car 5 5 m further back", "Move partner 5 by 5 m behind and 0 m to the left."),
    ],
)
def test_towards_us_and_further_back(text, instruction):
    """'3 m towards us' asked how far; '5 m further back' moved the car away from us, not back."""
    name, args = plan(text, partners=THREE)
    assert args["tasks"][0]["instruction"] == instruction, args


def test_a_partner_gone_by_an_undo_is_brought_back_by_redo():
    last = [{"agent": "relative_pose", "instruction": "Place partner 6 ...", "partner_id": "6"}]
    name, args = plan(
        "make it blue", partners=THREE, last_tasks=last, last_step="undid the last change (...)"
    )
    assert "taken away by the undo ('redo' brings it back)" in args["text"], args
    name, args = plan("make it blue", partners=THREE, last_tasks=last)
    assert "removed in the last change ('undo' brings it back)" in args["text"], args


@pytest.mark.parametrize(
    "text",
    [
        "remove car 9",
        "make car 9 red",
        "box car 9",
        "show car 9 through the building",
        "make car 3 red and car 9 blue",
    ],
)
def test_a_partner_that_is_not_there_is_refused_by_the_planner(text):
    """'remove car 9' reached the tool, and the user read 'Relative Pose Measurement: there is no
    partner 9'; a plan that names a partner not in the scene is refused whole, before any tool."""
    name, args = plan(text, partners=THREE)
    assert (name, args["text"]) == (
        "reply",
        "There is no car 9 in the scene (partners: 3, 5, 7, 2, 4). Nothing was changed.",
    )


def test_a_partner_the_plan_places_is_no_unknown_partner():
    name, args = plan("car 9 is a red suv at 39.95712, 116.31071", partners=THREE)
    assert name == "plan_tasks" and {t["partner_id"] for t in args["tasks"]} == {"9"}, args


PLACED_FIVE = [
    {**THREE[0], "ego_xy": [-12, 1]},
    {**THREE[1], "ego_xy": [20, -3]},
    {**THREE[2], "ego_xy": [-5, 4]},
    {**THREE[3], "ego_xy": [10, 2]},
    {**THREE[4], "ego_xy": [30, 0]},
]


@pytest.mark.parametrize(
    ("text", "ids"),
    [
        ("how many cars are behind us?", ["3", "7"]),
        ("how many cars are ahead of us?", ["5", "2", "4"]),
        ("how many partners are silver?", ["3"]),
        ("how many trucks are there?", ["3", "5"]),
        ("how many vans do we have?", ["2"]),
    ],
)
def test_how_many_counts_the_partners_that_fit(text, ids):
    """'how many cars are behind us?' listed all five partners."""
    name, args = plan(text, partners=PLACED_FIVE)
    assert args["about"] == ids and args["text"].startswith(f"{len(ids)} of the 5 partners"), args


@pytest.mark.parametrize(
    ("text", "ids"),
    [
        ("turn all trucks around", ["3", "5"]),
        ("turn every truck around", ["3", "5"]),
        ("rotate all the trucks 90 degrees left", ["3", "5"]),
        ("turn all black trucks around", ["5"]),
        ("turn them all around", ["3", "5", "7", "2", "4"]),
    ],
)
def test_turning_all_of_a_kind(text, ids):
    """'turn all trucks around' was not understood ('turn the trucks around' was)."""
    name, args = plan(text, partners=THREE)
    assert [t["partner_id"] for t in args["tasks"]] == ids, args


PLACED_8 = [
    {
        "agent": "relative_pose",
        "instruction": "Place partner 8 (sedan, white) 20 m ahead and 0 m to the left of the ego.",
        "partner_id": "8",
    },
    {"agent": "perspective", "instruction": "Box partner 8.", "partner_id": "8"},
]


@pytest.mark.parametrize(
    ("text", "last", "instruction"),
    [
        ("no, 30 m", PLACED_8, "Place partner 8 (sedan, white) 30 m ahead and 0 m to the left of the ego."),
        (
            "actually thirty metres",
            PLACED_8,
            "Place partner 8 (sedan, white) 30 m ahead and 0 m to the left of the ego.",
        ),
        (
            "sorry, 3 m to the left",
            PLACED_8,
            "Place partner 8 (sedan, white) 20 m ahead and 3 m to the left of the ego.",
        ),
        (
            "no, 5 m",
            [{"agent": "relative_pose", "instruction": "Move partner 4 3 m closer.", "partner_id": "4"}],
            "Move partner 4 5 m closer.",
        ),
        (
            "no, 4 m",
            [
                {
                    "agent": "relative_pose",
                    "instruction": "Move partner 4 by 0 m ahead and 2 m to the right.",
                    "partner_id": "4",
                }
            ],
            "Move partner 4 by 0 m ahead and 4 m to the right.",
        ),
    ],
)
def test_a_distance_alone_corrects_the_last_placement_or_move(text, last, instruction):
    """'add a white sedan 20 m ahead', 'no, 30 m' was 'not understood'."""
    partners = [*THREE, {"id": "8", "category": "sedan", "color": "white"}]
    name, args = plan(text, partners=partners, last_tasks=last, last_change_correctable=True)
    assert name == "plan_tasks" and args["revert_last"] is True, args
    assert args["tasks"][0]["instruction"] == instruction and args["tasks"][1:] == last[1:], args


def test_a_distance_alone_with_nothing_to_correct_says_so():
    name, args = plan("no, 30 m", partners=THREE, last_tasks=STEP_7, last_change_correctable=True)
    assert name == "reply" and args["text"].startswith("I can change a distance right after"), args
    both = [{**PLACED_8[0], "instruction": "Place partner 8 20 m ahead and 5 m to the right of the ego."}]
    name, args = plan("no, 30 m", partners=THREE, last_tasks=both, last_change_correctable=True)
    assert name == "reply" and args["text"].startswith(
        "Which distance: ahead or to the side? Say 'no, 30 m ahead' or 'no, 30 m to the right'."
    ), args
    # a place behind: its own words ('no, 30 m ahead' moved it from behind us to ahead)
    behind = [{**PLACED_8[0], "instruction": "Place partner 8 20 m behind and 3 m to the left of the ego."}]
    name, args = plan("no, 30 m", partners=THREE, last_tasks=behind, last_change_correctable=True)
    assert "Say 'no, 30 m behind' or 'no, 30 m to the left'." in args["text"], args


def test_a_comparison_with_a_partner_that_fits_nothing_says_so():
    """'is the van closer than the black truck?' after the black truck was repainted answered 'No: car
    1 (green van) is green.'"""
    partners = [{**p, "color": "white"} if p["id"] == "5" else p for p in PLACED_FIVE]
    for text in ["is the van closer than the black truck?", "is the motorbike closer than the van?"]:
        name, args = plan(text, partners=partners)
        assert name == "reply" and args["text"].startswith("No partner fits 'the "), args


def test_undo_or_a_question_for_an_answer_to_which_partner_is_done():
    """They were 'I still do not know which partner you mean by 'undo''."""
    question = "Which partner do you mean: car 3 (silver truck), car 5 (black truck)?"
    answer = "what partners are there?"
    name, args = _answered("make the truck red", answer, question=question, partners=THREE)
    assert (name, args) == plan(answer, partners=THREE), args
    name, args = _answered("make the truck red", "undo", question=question, partners=THREE, last_change="x")
    assert args["text"].startswith("OK, I dropped 'make the truck red'") and "(x)" in args["text"], args


@pytest.mark.parametrize(
    "text", ["add a blue car 1,200 m ahead", "move car 3 2000 m forward", "move car 3 1500 m closer"]
)
def test_a_place_farther_than_the_tools_take_is_refused_in_words(text):
    """'1,200 m' reached the tool and the user read 'invalid arguments for place_partner_relative:
    ahead_m = 1200: Input should be less than or equal to 1000'."""
    name, args = plan(text, partners=THREE)
    assert name == "reply" and "m is too far: I place and move partners at most 1000 m" in args["text"], args


def test_a_move_asks_how_far_only_for_a_partner_that_is_there():
    name, args = plan("move car 9", partners=THREE)
    assert (name, args["text"]) == (
        "reply",
        "There is no car 9 in the scene (partners: 3, 5, 7, 2, 4). Nothing was changed.",
    )
    name, args = plan("move it", partners=[])
    assert (name, args["text"]) == ("reply", "There are no partners yet to move. Nothing was changed.")


@pytest.mark.parametrize(
    ("text", "instruction"),
    [
        ("3 m towards us", "Move partner 3 3 m closer."),
        ("2 m away from us", "Move partner 3 2 m further away."),
    ],
)
def test_a_verbless_move_towards_or_away_from_us(text, instruction):
    name, args = plan(text, partners=THREE, focus="3")
    assert [t["instruction"] for t in args["tasks"]] == [instruction], args


def test_full_width_digits_are_digits():
    name, args = plan("make car ３ red", partners=THREE)
    assert [t["instruction"] for t in args["tasks"]] == ["Paint partner 3 red."], args


def test_a_question_asked_with_a_command_is_answered_with_it():
    """'what colour is car 12? make it red' painted car 12 and never said what colour it had been."""
    name, args = plan("what colour is car 12? make it red", partners=TWO, focus="7")
    assert [t["instruction"] for t in args["tasks"]] == ["Paint partner 12 red."], args
    assert args["answer"] == "Car 12 (black van) is black.", args
    assert "answer" not in plan("make car 12 red", partners=TWO)[1]


PARTNERS_WITH_LOOKS = [
    {**PLACED_FIVE[0], "asset": "suv"},
    {**PLACED_FIVE[1], "opacity": 0.5},
    {**PLACED_FIVE[2], "asset": "cesium_milk_truck"},
    *PLACED_FIVE[3:],
]


@pytest.mark.parametrize(
    ("text", "ids"),
    [
        ("which cars use the milk truck model?", ["7"]),
        ("which car uses the milk truck?", ["7"]),
        ("which cars have a model?", ["3", "7"]),
        ("which cars are transparent?", ["5"]),
        ("which cars are to our left?", ["7", "2"]),
        ("which trucks are behind us?", ["3"]),
        ("which trucks are silver?", ["3"]),
    ],
)
def test_which_questions_filter_by_model_opacity_side_and_kind(text, ids):
    """These listed every partner, as if all of them fitted."""
    name, args = plan(text, partners=PARTNERS_WITH_LOOKS)
    assert args.get("about") == ids, args


def test_a_which_question_it_cannot_filter_by_says_so():
    name, args = plan("which cars are parked?", partners=PARTNERS_WITH_LOOKS)
    assert args["text"].startswith("I cannot answer that exactly. What I know: 5 partners"), args


def test_a_distance_alone_corrects_a_move_to_a_place():
    """'move car 1 to 20 m ahead', 'no, 30 m' said it could only correct a move by metres."""
    last = [
        {"agent": "relative_pose", "instruction": "Place partner 3 20 m ahead of the ego.", "partner_id": "3"}
    ]
    name, args = plan("no, 30 m", partners=THREE, last_tasks=last, last_change_correctable=True)
    assert args["tasks"][0]["instruction"] == "Place partner 3 30 m ahead of the ego.", args


def test_more_than_all_of_it_transparent_is_refused():
    name, args = plan("make car 5 200 % transparent", partners=THREE)
    assert name == "reply" and args["text"].startswith("200 % is more than there is"), args


def test_a_question_that_asks_back_with_a_command_is_no_answer_to_attach():
    """'where is it? box car 2' with no focus: the question asked which partner; attaching its
    'text' raised KeyError and failed the turn."""
    name, args = plan("where is it? box car 2", partners=THREE)
    assert name == "plan_tasks" and "answer" not in args, args


def test_which_partner_after_a_completed_place_keeps_the_completed_command():
    """'move the truck' -> how far? -> '5 m forward' -> which truck? -> 'car 3' asked how far again,
    for ever."""
    question = plan("move the truck", partners=THREE)[1]["question"]
    name, asked = _answered("move the truck", "5 m forward", question=question, partners=THREE)
    assert name == "ask_user" and asked["question"].startswith(
        "Which partner do you mean for 'move the truck 5 m forward': car 3"
    ), asked
    name, args = _answered("move the truck", "car 3", question=asked["question"], partners=THREE)
    assert [t["instruction"] for t in args["tasks"]] == ["Move partner 3 by 5 m ahead and 0 m to the left."]


@pytest.mark.parametrize(
    ("command", "answer"), [("move car 3", "3 m towards us"), ("move car 3 towards us", "3 m")]
)
def test_towards_us_answers_how_far(command, answer):
    question = plan(command, partners=THREE)[1]["question"]
    name, args = _answered(command, answer, question=question, partners=THREE)
    assert [t["instruction"] for t in args["tasks"]] == ["Move partner 3 3 m closer."], args


def test_a_radial_move_corrected_with_a_way_asks_for_the_whole_move():
    last = [{"agent": "relative_pose", "instruction": "Move partner 3 4 m closer.", "partner_id": "3"}]
    name, args = plan("no, 6 m ahead", partners=THREE, last_tasks=last, last_change_correctable=True)
    assert name == "reply" and args["text"].startswith("The last move was closer"), args


@pytest.mark.parametrize(
    ("text", "ids"),
    [
        ("how many red cars are behind us?", ["7"]),
        ("which lorries are behind us?", ["3"]),
        ("what is the model of car 7?", None),
        ("which cars have no model?", ["5", "2", "4"]),
    ],
)
def test_which_questions_keep_their_qualifiers(text, ids):
    name, args = plan(text, partners=PARTNERS_WITH_LOOKS)
    if ids is None:  # about one partner: its model
        assert args["text"] == "Car 7 (red suv) uses the cesium_milk_truck model.", args
    else:
        assert args.get("about") == ids, args


@pytest.mark.parametrize(
    "text",
    [
        "how far is the nearest car from car 2?",
        "is car 2 hidden from the view?",
        "how many cars are there in the scene?",
    ],
)
def test_questions_that_name_no_unknown_partner_are_not_refused(text):
    name, args = plan(text, partners=PARTNERS_WITH_LOOKS)
    assert not args["text"].startswith(("No partner fits", "I cannot answer")), args


def test_a_place_asked_for_in_an_empty_scene_is_still_asked():
    name, args = plan("add a white sedan on the left and move it 2 m forward", partners=[])
    assert name == "ask_user" and args["question"].startswith("How far"), args


def test_a_colour_the_model_cannot_show_is_answered_as_noted():
    """'what colour is car 4?' said 'blue' while its milk truck model, which cannot be repainted, drew
    it in its own colours."""
    kept = [{"id": "4", "category": "truck", "color": "blue", "asset": "cesium_milk_truck",
             "keeps_own_colours": "Cesium Milk Truck"}, TWO[1]]  # fmt: skip
    expected = "Car 4 (blue truck) is noted as blue, but its Cesium Milk Truck model keeps its own colours."
    assert plan("what colour is car 4?", partners=kept) == ("reply", {"text": expected, "about": ["4"]})
    assert plan("is car 4 blue?", partners=kept)[1]["text"].startswith("Yes: car 4 (blue truck) is noted as")
    assert plan("what colour is car 12?", partners=kept)[1]["text"] == "Car 12 (black van) is black."


def test_kinds_the_bank_has_no_model_for_are_kinds_all_the_same():
    name, args = plan(
        "Partner car 7 is a blue motorcycle at 39.95712, 116.31071: mark it and box it", partners=TWO
    )
    assert args["tasks"][0]["instruction"].startswith("Place partner 7 (motorbike, blue)"), args
    bikes = [*TWO, {"id": "9", "category": "motorbike", "color": "blue"}]
    assert plan("how many motorbikes are there?", partners=bikes)[1]["text"] == (
        "1 of the 3 partners: car 9 (blue motorbike)."
    )
    painted = plan("make the motorbike red", partners=bikes)[1]
    assert painted["tasks"][0]["instruction"] == "Paint partner 9 red."


def test_the_hidden_ones_are_also_those_the_user_took_out_of_the_picture():
    """'show the hidden ones' after 'hide car 12' showed only car 7 through its building."""
    partners = [TWO[0], {**TWO[1], "shown": False}]
    behind = {"ids": ["7"], "definition": "behind a building"}
    for text in ("show the hidden ones", "show every hidden partner"):
        _, args = plan(text, partners=partners, hidden=behind)
        assert [t["instruction"] for t in args["tasks"]] == [
            "Show partner 12 in the picture again.",
            "Compute the render view of partner 7.",
            "Show partner 7 through occluders.",
        ], text
    # behind buildings, said so: those only; with none taken out, as before
    _, args = plan("let me see every partner hidden behind buildings", partners=partners, hidden=behind)
    assert [t["partner_id"] for t in args["tasks"]] == ["7", "7"]
    _, args = plan("show the hidden ones", partners=TWO, hidden=behind)
    assert [t["partner_id"] for t in args["tasks"]] == ["7", "7"]


@pytest.mark.parametrize(
    ("text", "instructions"),
    [
        ("turn car 3 to face car 5", ["Turn partner 3 to face partner 5."]),
        ("make the van face the red suv", ["Turn partner 2 to face partner 7."]),
        ("point car 4 at car 3", ["Turn partner 4 to face partner 3."]),
        ("turn car 2 the same way as car 7", ["Turn partner 2 the same way as partner 7."]),
        ("car 4 should face the same way as the van", ["Turn partner 4 the same way as partner 2."]),
    ],
)
def test_a_partner_is_turned_to_face_another_or_as_another_faces(text, instructions):
    """'turn car 4 to face car 1' was refused: there was no way to name another partner."""
    _, args = plan(text, partners=PLACED_FIVE)
    assert [t["instruction"] for t in args["tasks"]] == instructions


def test_facing_another_partner_is_answered_and_its_partner_must_exist():
    faces = [  # car 3 at (-12, 1) facing ahead (yaw 0), towards car 4 at (30, 0); car 5 faces left
        {**PLACED_FIVE[0], "yaw_deg": 0},
        {**PLACED_FIVE[1], "yaw_deg": 90},
        *PLACED_FIVE[2:4],
        {**PLACED_FIVE[4], "yaw_deg": 0},
    ]
    said = plan("does car 3 face car 4?", partners=faces)[1]["text"]
    assert said == "Yes: car 3 (silver truck) faces car 4 (white hatchback) (within 1 degrees)."
    said = plan("does car 3 face car 7?", partners=faces)[1]["text"]  # at (-5, 4): 23 degrees left
    assert said == "Yes: car 3 (silver truck) faces car 7 (red suv) (within 23 degrees)."
    said = plan("does car 5 face car 4?", partners=faces)[1]["text"]
    assert said == "No: car 5 (black truck) faces 73 degrees away from car 4 (white hatchback)."
    said = plan("is car 5 facing the same way as car 3?", partners=faces)[1]["text"]
    assert said == "No: car 5 (black truck) and car 3 (silver truck) face 90 degrees apart."
    assert plan("turn car 3 to face car 9", partners=faces)[1]["text"].startswith("There is no car 9")


def test_specialist_turns_towards_or_as_another_partner():
    assert specialist_call("relative_pose", "Turn partner 3 to face partner 5.", {}) == (
        "turn_partner",
        {"partner_id": "3", "towards": "5"},
    )
    assert specialist_call("relative_pose", "Turn partner 2 the same way as partner 7.", {}) == (
        "turn_partner",
        {"partner_id": "2", "same_as": "7"},
    )


def test_white_space_is_read_as_one_space_and_lines_as_clauses():
    """A pasted message: its runs of blank lines and spaces made some patterns take minutes, and
    'make car 7 red' / 'hide car 12' on two lines hid both (the line break read as a space)."""
    assert plan("make   car 12   red", partners=TWO) == plan("make car 12 red", partners=TWO)
    _, args = plan("make car 7 red\n\n\n  hide car 12", partners=TWO)
    assert [t["instruction"] for t in args["tasks"]] == [
        "Paint partner 7 red.",
        "Hide partner 12 from the picture.",
    ]
    assert plain_text("car" + " " * 2000 + "x\r\n") == "car x"


def test_a_long_list_of_partners_is_read_without_backtracking_for_ever():
    """'car 1, ' 30 times never came back: '\\s*#?\\s*' let each space be read two ways (2**30)."""
    name, args = plan("car 12, " * 40, partners=TWO)
    assert name == "reply", args
    name, args = plan(", ".join(["car 7 red", "car 12 blue"] * 20), partners=TWO)
    assert [t["instruction"] for t in args["tasks"]] == ["Paint partner 7 red.", "Paint partner 12 blue."]


@pytest.mark.parametrize(
    ("text", "phrase"),
    [
        ("remove the two-wheelers", "the two-wheelers"),  # read 'the two' as the two silver ones
        ("delete the ones on fire", "the ones on fire"),
        ("hide the broken ones", "the broken ones"),
    ],
)
def test_a_plural_it_cannot_read_is_never_the_partners_talked_about_last(text, phrase):
    """After 'which cars are silver?', 'remove the two-wheelers' removed the three silver ones."""
    name, args = plan(text, partners=THREE, asked_about=["3", "5"], focus="7")
    assert name == "reply" and args["text"].startswith(f"No partner fits '{phrase}'"), args


def test_a_two_wheeler_with_no_place_is_asked_where_as_a_car_is():
    for text in ("add a scooter", "add a red motorbike"):
        name, args = plan(text, partners=TWO)
        assert name == "ask_user" and args["question"].startswith("Where is it?"), (text, args)
    _, args = plan("add a yellow moped 12 m ahead", partners=TWO)
    assert args["tasks"][0]["instruction"].startswith("Place partner 13 (scooter, yellow) 12 m ahead"), args


def test_a_new_command_given_as_an_answer_asks_its_own_how_far_and_takes_the_answer():
    """'add a red truck 15 m behind us on the left' as the answer to 'how far to the left?' was
    'I still do not know how far...', and its own answer '3 m' was then not understood."""
    asked = "How far to the left? Say it in metres: '3 m'."
    truck = "add a red truck 15 m behind us on the left"
    name, args = _answered(
        "add a black sedan 20 m ahead in the left lane", truck, question=asked, partners=TWO
    )
    assert (name, args["question"]) == ("ask_user", f"{asked} (for {truck!r})")
    name, args = _answered(
        "add a black sedan 20 m ahead in the left lane", "3 m", question=args["question"], partners=TWO
    )
    assert args["tasks"][0]["instruction"].startswith(
        "Place partner 13 (truck, red) 15 m behind and 3 m to the left"
    )


def test_a_partner_hidden_both_ways_is_counted_once():
    """'how many partners are hidden?' said '2 of the 5' for car 12, behind a building and taken out."""
    partners = [TWO[0], {**TWO[1], "shown": False}]
    behind = {"ids": ["12"], "definition": "behind a building"}
    name, args = plan("how many partners are hidden?", partners=partners, hidden=behind)
    assert args["text"].startswith("1 of the 2 partners: "), args
    assert args["about"] == ["12"]


def test_any_or_all_partners_facing_a_way_is_asked_of_every_partner():
    """'are any partners facing us?' answered for the one partner talked about last."""
    faces = [{**PLACED_FIVE[0], "yaw_deg": 0}, {**PLACED_FIVE[1], "yaw_deg": 90}, *PLACED_FIVE[2:4]]
    faces.append({**PLACED_FIVE[4], "yaw_deg": 0})  # car 3 behind us and car 4 ahead, both facing ahead
    said = plan("are any partners facing us?", partners=faces, focus="4")[1]
    assert (said["text"], said["about"]) == ("Yes: car 3 (silver truck) faces us.", ["3"])
    said = plan("do all cars face away from us?", partners=faces)[1]["text"]
    assert said == "No: only car 4 (white hatchback) faces away from us."


@pytest.mark.parametrize(
    "text", ["how big is car 3?", "what size is car 3?", "how long is the silver truck?"]
)
def test_a_partners_size_is_answered(text):
    """'how big is the motorbike?' was not understood."""
    partners = [{**THREE[0], "size_m": [7.5, 2.5, 3.4], "boxed": True}, *THREE[1:]]
    said = plan(text, partners=partners)[1]
    assert said == {
        "text": "Car 3 (silver truck) is 7.5 x 2.5 x 3.4 m (length x width x height; boxed).",
        "about": ["3"],
    }


@pytest.mark.parametrize(
    ("text", "ids", "model"),
    [
        ("give the van the jeep model", ["2"], "jeep"),
        ("give both trucks the bus model", ["3", "5"], "bus"),
        ("use the milk truck for both trucks", ["3", "5"], "milk truck"),  # asked which of all five
    ],
)
def test_model_swaps_in_more_words(text, ids, model):
    _, args = plan(text, partners=THREE, focus="7")
    assert [t["instruction"] for t in args["tasks"]] == [
        f"Use the '{model}' model for partner {i}." for i in ids
    ]


def test_more_after_an_opacity_set_is_a_step_the_same_way():
    """'make it 50% transparent', then 'a bit more': 'doing the last change again would change nothing'."""
    last = [
        {
            "agent": "foreground_rendering",
            "instruction": "Set the opacity of partner 7 to 0.5.",
            "partner_id": "7",
        }
    ]
    context = {"partners": TWO, "last_tasks": last, "last_change_correctable": True}
    _, args = plan("a bit more", **context, last_change="car 7 (red suv): opacity 1.00 -> 0.50")
    assert [t["instruction"] for t in args["tasks"]] == ["Make partner 7 more transparent by 0.1."]
    _, args = plan("even more", **context, last_change="car 7 (red suv): opacity 0.20 -> 0.50")
    assert [t["instruction"] for t in args["tasks"]] == ["Make partner 7 more opaque by 0.2."]
    name, args = plan("again", **context, last_change="car 7 (red suv): opacity 1.00 -> 0.50")
    assert name == "reply" and args["text"].startswith("Doing the last change again would change nothing")


def test_counting_the_partners_in_the_picture_or_in_view_leaves_out_those_taken_out():
    """'how many partners are in the picture?' after 'hide car 5' listed all five."""
    partners = [{**p, "visible": True} for p in THREE]
    partners[1], partners[2] = {**partners[1], "shown": False}, {**partners[2], "visible": False}
    for text in ("how many partners are in the picture?", "how many are in the picture?"):
        assert plan(text, partners=partners)[1]["about"] == ["3", "7", "2", "4"], text
    assert plan("how many cars can I see?", partners=partners)[1]["about"] == ["3", "2", "4"]


@pytest.mark.parametrize(
    ("text", "start"),
    [
        ("point the camera at car 3", "Which partner should face car 3?"),  # not the one talked about last
        ("turn car 4 to face away from car 3", "I can turn a partner to face another partner"),  # not towards
        ("turn car 4 to face car 2, sorry, I mean face car 3", "Say it again in one go"),  # not cars 4 and 2
        ("make car 4 face car 2, no, car 3", "Car 3 cannot be turned to face itself"),
    ],
)
def test_a_turn_towards_another_partner_never_guesses_who_turns(text, start):
    name, args = plan(text, partners=PLACED_FIVE, focus="4")
    assert name == "reply" and args["text"].startswith(start), args


def test_the_words_near_new_readings_keep_their_old_meaning():
    """From the review: 'the ones you listed', 'at all', 'once more' after an opacity set."""
    name, args = plan("make the ones you listed blue", partners=THREE, asked_about=["3", "5"])
    assert (name, args.get("options")) == ("ask_user", ["car 3 (silver truck)", "car 5 (black truck)"]), args
    name, args = plan("does the van face us at all?", partners=[{**THREE[3], "yaw_deg": 0}, *THREE[:3]])
    assert args["about"] == ["2"], args
    last = [
        {
            "agent": "foreground_rendering",
            "instruction": "Set the opacity of partner 7 to 0.5.",
            "partner_id": "7",
        }
    ]
    name, args = plan("once more", partners=TWO, last_tasks=last, last_change_correctable=True)
    assert name == "reply" and args["text"].startswith("Doing the last change again would change nothing")
