"""``RulesChatModel``: an offline, deterministic chat model that understands plain English commands.

It is a real LangChain ``BaseChatModel`` (``bind_tools`` binds OpenAI-format tool schemas, exactly
as a provider model does) and sees only what any LLM of the graph sees: the system prompt with
the JSON context block (``<context>...</context>``), the instruction or the user's command, and
earlier tool results. From the bound tools it knows which agent it is serving:

- as the **Task Management** agent it reads the command with regular expressions (stitch, place
  a partner by GPS or by offset, load a partners file, box, asset, colour, see-through,
  transparency, remove, hidden partners, undo/redo, corrections, video) and emits one of
  ``plan_tasks`` / ``ask_user`` / ``undo`` / ``redo`` / ``reply``, with instructions written in
  the canonical sentences of the prompts' examples;
- as a **specialist** it turns one instruction (canonical, or the user's own wording) into the
  arguments of one of its tools;
- after a tool error it does not guess: it answers in one sentence without a tool call, so the
  graph reports the error to the user.

No network, no randomness: the same messages give the same answer.
"""

from __future__ import annotations

import difflib
import json
import math
import re
import unicodedata
from collections.abc import Sequence
from typing import Any

from langchain_core.callbacks import CallbackManagerForLLMRun
from langchain_core.language_models import BaseChatModel
from langchain_core.messages import AIMessage, BaseMessage, HumanMessage, SystemMessage, ToolMessage
from langchain_core.outputs import ChatGeneration, ChatResult
from langchain_core.utils.function_calling import convert_to_openai_tool

from chatstitch.tools.agent_pose import FACING_TOLERANCE_DEG, MAX_OFFSET_M, facing_words
from chatstitch.tools.pose import bearing_deg, degrees_apart, wrap_deg_180

CONTEXT_RE = re.compile(r"<context>\s*(\{.*\})\s*</context>", re.S)
NUM = r"[-+]?\d+(?:\.\d+)?"
VEHICLE = (
    r"(?:partner|car|vehicle|truck|van|suv|sedan|bus|hatchback|pickup|jeep|lorry|coach|taxi|cab"
    r"|motorbike|motorcycle|scooter|moped|bicycle|id)"
)
_NOT_A_UNIT = (
    r"(?![\d.]*\s*(?:m|metres|meters|metre|meter|km|deg|degrees|°|%|percent|per cent|pct)(?![a-z]))(?!\.\d)"
)
ID_RE = re.compile(
    rf"\b{VEHICLE}s?\s*(?:car\s*|vehicle\s*)?(?:#|no\.?\s*|number\s*)?(\d+)\b{_NOT_A_UNIT}|#(\d+)\b", re.I
)
# "cars 3 and 5", "car 2, 3 and 4", "cars 1 through 3": the ids after the first one of a mention
ID_LIST_RE = re.compile(rf"(?:\s*(?:,\s*and|,|and|&|or)\s*#?(\d+)\b{_NOT_A_UNIT})", re.I)
ID_RANGE_RE = re.compile(rf"\s*(?:-|to|through|thru|until)\s*#?(\d+)\b{_NOT_A_UNIT}", re.I)
NUMBER_WORDS = (
    "zero one two three four five six seven eight nine ten eleven twelve thirteen fourteen fifteen "
    "sixteen seventeen eighteen nineteen twenty"
).split()
_TENS = "twenty thirty forty fifty sixty seventy eighty ninety".split()
_IMPERIAL_UNIT = r"(?:feet|foot|ft|yards?|yds?)"
_ANY_LENGTH = rf"(?:m|metres?|meters?|{_IMPERIAL_UNIT})"  # a distance's unit, metric or imperial
# "ten metres", "twenty-five meters", "30 feet": distances as the tools take them (metres, digits);
# and "ninety degrees", "fifty percent"
NUMBER_PHRASE = rf"(?:{'|'.join(_TENS)})(?:[- ](?:{'|'.join(NUMBER_WORDS[1:10])}))?|{'|'.join(NUMBER_WORDS)}"
"""'fifteen', 'twenty-five', 'forty two'."""
DISTANCE_WORDS_RE = re.compile(
    rf"\b({NUMBER_PHRASE})"
    rf"(?=\s+(?:{_ANY_LENGTH}|degrees?|deg|percent|per\s+cent|%)(?![a-z]))",
    re.I,
)
IMPERIAL_RE = re.compile(rf"({NUM})\s*({_IMPERIAL_UNIT})(?![a-z])", re.I)
METRES_PER = {"f": 0.3048, "y": 0.9144}
# "5 km", "50 cm", "300 mm": metres for the tools
METRIC_RE = re.compile(
    rf"({NUM})\s*(km|kilomet(?:re|er)s?|cm|centimet(?:re|er)s?|mm|millimet(?:re|er)s?)(?![a-z])", re.I
)
METRES_PER_METRIC = {"k": 1000.0, "c": 0.01, "m": 0.001}
_SOME_LENGTH = rf"(?=\s*(?:{_ANY_LENGTH}|km|cm|mm)(?![a-z]))"
# numbers before a length written with a thousands separator, a decimal comma or an exponent:
# "1,200 m", "2,5 m", "1e5 m" (else "1,200" reads as car 1 and 200 m)
THOUSANDS_RE = re.compile(rf"\b(\d{{1,3}}(?:,\d{{3}})+)(?:\.\d+)?{_SOME_LENGTH}")
DECIMAL_COMMA_RE = re.compile(rf"\b(\d+),(\d{{1,2}}){_SOME_LENGTH}")
EXPONENT_RE = re.compile(rf"\b(\d+(?:\.\d+)?[eE][-+]?\d+){_SOME_LENGTH}")
NUMBER_WORD_RE = re.compile(rf"\b({VEHICLE}s?\s+(?:number\s+)?)({'|'.join(NUMBER_WORDS)})\b", re.I)
_HEMI_NS = r"\s*°?\s*(?:([NS])(?![a-z]))?"
_HEMI_EW = r"\s*°?\s*(?:([EW])(?![a-z]))?"
NEXT_NUMBER_WORD_RE = re.compile(
    rf"(\b{VEHICLE}s?\s+(?:number\s+)?#?\d+(?:\s*(?:,\s*and|,|and|&|or|to|through|thru|until)\s*#?\d+)*"
    rf"\s*(?:,\s*and|,|and|&|or|to|through|thru|until)\s*)({'|'.join(NUMBER_WORDS)})\b",
    re.I,
)
GPS_DECIMALS_RE = re.compile(rf"({NUM}){_HEMI_NS}\s*(?:,|;|/|\s)\s*({NUM}){_HEMI_EW}", re.I)
GPS_AT_RE = re.compile(
    rf"\b(?:at|gps|position|located at|lat(?:itude)?)\s*[:=]?\s*({NUM}){_HEMI_NS}"
    rf"\s*(?:,|;|/|\s)\s*(?:lon(?:gitude)?\s*[:=]?\s*)?({NUM}){_HEMI_EW}",
    re.I,
)
HEADING_RE = re.compile(
    rf"\b(?:heading|hdg|bearing|(?:fac(?:e|es|ing)|pointing|oriented)(?:\s+at)?)\s*(?:of\s*|is\s*|to\s*|=\s*|:\s*)?({NUM})"
    rf"(?![\d.])(?!\s*{_ANY_LENGTH}\b)"
    r"(?!\s*(?:°|deg(?:rees?)?)?\s*(?:to\s+)?(?:the\s+|our\s+|my\s+|its\s+)?(?:left|right)\b)"
    rf"|({NUM})\s*(?:deg(?:rees)?|°)\s*(?:heading|bearing)",
    re.I,
)
LENGTH_UNIT = r"(?:m|metres|meters|metre|meter)"
SIZE3_RE = re.compile(rf"({NUM})\s*(?:m\s*)?(?:by|x|×|\*)\s*({NUM})\s*(?:m\s*)?(?:by|x|×|\*)\s*({NUM})", re.I)
# "5 m long" / "a 5 m length", and "length 5 m" (read first: in "length 5 m width 2 m" the 5 is no width)
SIZE_WORD_RE = {
    key: (
        re.compile(rf"\b{noun}\s*(?:of\s*|=\s*|:\s*|is\s*)?({NUM})\s*{LENGTH_UNIT}?(?![a-z\d])", re.I),
        re.compile(
            rf"({NUM})\s*{LENGTH_UNIT}\s+(?:{adjective})\b|\ban?\s+({NUM})\s*{LENGTH_UNIT}\s+{noun}\b", re.I
        ),
    )
    for key, noun, adjective in (
        ("length_m", "length", "long"),
        ("width_m", "width", "wide"),
        ("height_m", "height", "high|tall"),
    )
}
AHEAD_RE = re.compile(
    rf"({NUM})\s*{LENGTH_UNIT}\s+(ahead|in front|forwards?|behind|back(?:wards?)?|to the rear)", re.I
)
# the direction first: "move car 3 forward 2 m", "shift the van back by 3 metres"
AHEAD_FIRST_RE = re.compile(
    rf"\b(ahead|forwards?|back(?:wards?)?)\s+(?:by\s+)?({NUM})\s*{LENGTH_UNIT}\b", re.I
)
# the side first: "move it left 2 m" ("the car on the left 2 m forward": which car, not which way)
SIDE_FIRST_RE = re.compile(
    r"\b(?<!on the )(?<!on our )(?<!on my )(?:to\s+the\s+)?(left|right)"
    rf"\s+(?:by\s+)?({NUM})\s*{LENGTH_UNIT}\b",
    re.I,
)
# along the line to the ego: "move the truck 4 m closer", "push car 4 10 m further away"
DISTANCE_RE = re.compile(rf"\b{NUM}\s*{LENGTH_UNIT}(?![a-z])", re.I)
DIRECTION_RE = re.compile(
    r"\b(?:forwards?|ahead|in front|back(?:wards?)?|behind|to the rear|left|right"
    r"|closer|nearer|further|farther)\b"
)
CLOSER_BY_RE = re.compile(
    rf"\b(closer|nearer|further|farther)(\s+away)?\s+by\s+({NUM}\s*{LENGTH_UNIT})\b", re.I
)
RADIAL_RE = re.compile(  # "4 m closer", "3 m towards us", "5 m away from us" (not "5 m further back")
    rf"({NUM})\s*{LENGTH_UNIT}\s+(closer|nearer|towards?(?=\s+(?:us|me|our car)\b)|further|farther"
    r"|away(?=\s+from\s+(?:us|me|our car)\b))\b"
    r"(?!\s+(?:back|backwards?|forwards?|ahead|behind|left|right)\b)",
    re.I,
)
CLOSER_WORDS = ("closer", "nearer", "toward")
SIDE_RE = re.compile(rf"({NUM})\s*{LENGTH_UNIT}\s+(?:to\s+(?:the|our|my)\s+|on\s+the\s+)?(left|right)", re.I)
# "30 m ahead, 5 to the right": a side's number without its unit, after a length with one
UNITLESS_SIDE_RE = re.compile(
    rf"(?:,|\band\b)\s*({NUM})\s+(?:to\s+(?:the|our|my)\s+|on\s+the\s+)?(left|right)\b", re.I
)
SIDE_ONLY_RE = re.compile(r"\b(?:on|to)\s+(?:the|our|my)\s+(left|right)\b|\bin\s+the\s+(left|right)\s+lane\b")
PATH_RE = re.compile(r"(?<![\w@])((?:~|\.{1,2})?(?:[\w.\-]+)?(?:[/\\][\w.\-]+)+|[\w.\-]+\.json)\b")
PRONOUN_RE = re.compile(
    r"\b(it|its|it's|that one|this one|that car|this car|the car|the partner|him|her)\b", re.I
)
SAME_COLOUR_RE = re.compile(
    rf"\b(?:(?:in|to)\s+)?(?:the\s+)?(?:same\s+colou?r\s+as|colou?r\s+of|match(?:es)?(?:\s+the\s+colou?r\s+of)?)\s+"
    rf"(?P<ref>(?:the\s+)?{VEHICLE}\s*(?:#\s*)?\d+|#?\d+\b|the\s+[a-z]+(?:\s+(?!one\b)[a-z]+)?)",
    re.I,
)
EVERY_PARTNER_RE = re.compile(
    r"\b(?:each|every|all(?:\s+the)?)\s+(?:partners?|cars?|vehicles?)\b|\bthe\s+(?:partners|cars|vehicles)\b"
    r"|\ball of them\b"
)
SAME_COLOUR_ASKED_RE = re.compile(
    r"^\s*(?:is|are|does|do)\s+(?P<a>.+?)\s+(?:(?:have\s+)?the same colou?r as|match(?:es)?)\s+(?P<b>.+?)\W*$"
)
QUESTION_START_RE = re.compile(r"\s*(?:what|which|where|how|why|who|is|are|does|do)\b.*\?\s*$", re.I)
MATCH_TO_RE = re.compile(
    rf"^\s*match\s+(?P<who>(?:the\s+)?{VEHICLE}s?\s*(?:#\s*)?\d+(?:\s*(?:,|and|&)\s*(?:{VEHICLE}\s*)?#?\d+)*|#?\d+"
    r"|it|them|the\s+[a-z]+(?:\s+[a-z]+)?)\s+(?:to|with)\s+",
    re.I,
)
QUESTION_RE = re.compile(
    r"^\s*(?P<word>is|are|where(?:'s| is| are)|what colou?r (?:is|are)|what(?:'?s| is) the colou?r of"
    r"|(?:what|which) (?:3d )?model (?:does|do|is|are)|(?:in )?(?:which|what) camera (?:sees|is|has|shows)"
    r"|how far(?: away)?(?: from (?:us|me|the ego))? (?:is|are)"
    r"|which way (?:is|are|does|do)|what(?:'?s| is) the heading of|what heading (?:is|does|has)"
    r"|how (?:transparent|opaque|see-through) (?:is|are)|what(?:'?s| is) the (?:opacity|transparency) of"
    r"|what opacity (?:is|does|has)|(?:what|which) direction (?:is|are|does|do)"
    r"|how (?:is|are)(?=[^?]*\boriented\b)"
    r"|how (?:big|large|long|wide|tall|high) (?:is|are)|what(?:'?s| is) the size of|what size (?:is|are))\b"
)
# the whole command is an undo or redo: a count in it can only be the number of steps
HISTORY_RE = re.compile(
    r"\s*(?:(?:oops|actually|ok|okay|please|can you|could you|would you)[,!]?\s+)*"
    r"(?P<verb>undo|redo|go back|revert|take (?:that|it) back)"
    r"(?:\s+(?:that|it|this|please|pls|plz|thanks|again|the|last|changes?|steps?|times|everything|all"
    r"|twice|thrice|both|two|three|four|five|x?\d+))*\s*[.!?]*\s*"
)
EXCEPT_RE = re.compile(
    r"\b(?:except|but not|and not|other than|apart from|excluding|rather than|instead of)\b|,\s*not\b"
    r"|\bbut\s+(?:leave|keep)\b"  # "make car 3 red but leave car 1 alone", "hide car 3 but keep car 4"
    rf"|\bbut\s+(?=(?:{VEHICLE}|#|the)\b)"  # "hide all trucks but car 4"
    r"|(?<=\ball)\s+but\b|(?<=\beverything)\s+but\b|(?<=\beveryone)\s+but\b",  # "hide all but car 4"
    re.I,
)
# one more new partner in the same command: "... and a van 10 m behind", "..., and another bus at ..."
ANOTHER_ONE = (
    rf"(?:(?:an?|another)\s+(?:[a-z]+\s+){{0,3}}?{VEHICLE}\b|another one\b)"
    rf"(?=[^,;]*?(?:\d\s*m\b|\bat\s+{NUM}))"
)
# the verbs a command (or one clause of it) starts with
COMMAND_VERB = (
    r"(?:don't|do not|never|keep|leave|make|paint|colou?r|show|use|remove|delete|erase"
    r"|add|set|turn|rotate|spin|flip|change|give|put|place"
    r"|spawn|render|load|stitch|swap|replace|hide|unhide|move|shift|push|nudge|drive|bring|take|drop|undo"
    r"|redo|restore|reposition|relocate|let\s+me|get\s+rid|box|mark|measure)"
)
# "remove car 3 and make car 2 blue": a new clause starts where a command verb follows
CLAUSE_RE = re.compile(
    r"\s*(?:,\s*and then|,\s*then|,\s*and|;|\band then\b|\bthen\b|\band also\b|\band\b|,|[.!?]"
    r"|,?\s*\bbut\b)\s+"
    rf"(?=(?:(?:please|just|only|actually|also|maybe|then|now|could you|can you)\s+)*{COMMAND_VERB}\b"
    rf"|{VEHICLE}\s*(?:#\s*)?\d+\s+(?:more|less|fully|half|a bit|\d)"  # "... and car 4 more transparent"
    # "..., and car 11 is a red bus at ...", "... and car 11 at 39.95702, 116.31081"
    rf"|{VEHICLE}\s*(?:#\s*)?\d+\s+(?:is\s+(?:an?|the)\s|(?:is\s+)?at\s+{NUM})"
    # "turn car 1 to face us and car 4 to face north", "car 1 faces north and car 3 faces south"
    rf"|{VEHICLE}\s*(?:#\s*)?\d+\s+(?:to\s+(?:face|heading)|fac(?:es|ing)|should\s+face)\b"
    rf"|{ANOTHER_ONE})",  # "add a bus 20 m ahead and a van 10 m behind"
    re.I,
)
VERBLESS_MOVE_RE = re.compile(
    rf"\s*(?:(?:and|then|now|ok|okay|another|also)[,]?\s+)*{NUM}\s*{LENGTH_UNIT}\s+"
    r"(?:closer|nearer|further(?:\s+away)?|farther(?:\s+away)?|forwards?|ahead|back(?:wards?)?"
    r"|towards?\s+(?:us|me)|away\s+from\s+(?:us|me)"
    r"|(?:to\s+the\s+)?(?:left|right))(?:\s+(?:please|too|more))?\s*[.!]*\s*",
    re.I,
)
STARTS_WITH_VERB = re.compile(
    rf"\s*(?:(?:please|just|only|actually|also|maybe|then|now)\s+)*{COMMAND_VERB}\b", re.I
)
ADD_VERB = r"(?:add|put|place|spawn|insert|create|there is|there's|new)"  # a new partner
# words a clause may start with before what it asks ("please", "and", "wait, ...")
_LEAD_IN = r"\s*(?:(?:please|i said|and|but|so|ok|okay|wait|no|oh|hmm|actually|sorry)[,!]?\s+)*"
_NEGATION = r"(?:don't|do not|never|no need to)"
_KEEP_DRAWN = rf"{_NEGATION}\s+(?:hide|conceal)\b"  # "don't hide car 3": drawn, as it is or again
# a clause that asks for nothing to happen: "don't remove car 3", "keep car 3" (in "keep car 3, remove
# car 4"), "... but don't remove it"; hiding and see-through read their own negations
NEGATED_RE = re.compile(
    rf"{_LEAD_IN}"
    rf"(?:(?:i|we)\s+)?(?:{_NEGATION}\s+"
    r"(?:remove|delete|erase|drop|get rid of|make|paint|colou?r|change|turn|set|add|put|place|move|shift|push"
    r"|use|load|stitch|box|(?:want|need|wish|like)(?!\s+to\s+see\b))\b|(?:keep|leave)\s+(?!.*\bout of\b))",
    re.I,
)
KEEP_DRAWN_RE = re.compile(
    rf"{_LEAD_IN}{_KEEP_DRAWN}",
    re.I,
)
# the command takes itself back: "remove car 3 - no wait, don't"
CANCELLED_RE = re.compile(
    r"\b(?:no|wait|actually|oh|hmm)\b[\s,!.-]*(?:wait[\s,!.-]*)?"
    r"(?:don't|do not|cancel|never ?mind|forget it)\W*$"
)
# the whole command says not to do what was just done
TAKE_BACK_RE = re.compile(
    r"\s*(?:(?:no|nope|wait|actually|oh|hmm|sorry|oops)[\s,!.-]+)*(?:please\s+)?(?:don't|do not)"
    r"(?:\s+(?:do\s+)?(?:that|it|this))?(?:\s+please)?[\s.!]*"
)
PAINT_WORDS = (
    r"\b(?:make|paint|colou?r|change|set|recolou?r|be|want|like|give|use)\b"  # "turn" too, but in a turn
)
PAINT_VERB = re.compile(r"\b(?:make|paint|colou?r|turn|change|set|recolou?r)\b")
MOVE_VERB = r"\b(?:move|shift|push|nudge|slide|bring|pull|drive|reposition|relocate)\b"  # one that exists
# a partner turned in place: "turn car 2 around", "rotate it 90 degrees to the left", "spin the van 45"
TURN_RE = re.compile(
    rf"\b(?:turn|rotate|spin|flip)\s+(?P<who>it|them(?:\s+all)?|all(?:\s+(?:of\s+them|partners|cars))?"
    rf"|{VEHICLE}s?\s*(?:#\s*)?\d+(?:\s*(?:,|and|&)\s*(?:{VEHICLE}\s*)?#?\d+)*|#\d+|the\s+[a-z]+(?:\s+[a-z]+)?"
    r"|(?:all|every|each|both)(?:\s+(?:of\s+)?the)?\s+[a-z]+(?:\s+[a-z]+)??)"  # "all trucks", "both vans"
    r"\s+(?:(?P<around>(?:a)?round|the other way)\b"
    rf"|(?:by\s+)?(?P<deg>{NUM})\s*(?:°|deg(?:rees?)?\b)?(?:\s*(?:to\s+(?:the|its)\s+)?"
    r"(?P<way>left|right|clockwise|anti-?clockwise|counter-?clockwise|ccw|cw)\b)?"
    r"|(?:to\s+(?:the|its)\s+)?(?P<side>left|right)\b"
    r"|(?P<bit>a\s+(?:little\s+)?bit|slightly|a\s+little|a\s+touch)\s+(?:to\s+(?:the|its)\s+)?(?P<bitway>left|right)\b)",
    re.I,
)
SLIGHT_TURN_DEG = 15.0
"""A turn "a bit to the left", in degrees."""
TURN_VERB_RE = re.compile(r"\s*(?:please\s+)?(?:turn|rotate|spin)\b", re.I)
# "turn 90 left", "rotate by 45 degrees": what "it" is
TURN_IT_RE = re.compile(
    rf"^\s*(?:turn|rotate|spin)\s+(?:it\s+)?(?:by\s+)?(?P<deg>{NUM})\s*(?:°|deg(?:rees?)?\b)?\s*(?:to\s+(?:the|its)\s+)?"
    r"(?P<way>left|right|clockwise|anti-?clockwise|counter-?clockwise|ccw|cw)?\s*[.!]*\s*$",
    re.I,
)
# "car 2 faces the wrong way": turned round
FACING_RE = re.compile(
    r"^\s*(?P<who>.+?)\s+(?:is\s+)?(?:fac(?:es|ing)|pointing|points)\s+the\s+(?:other|wrong|opposite)\s+way\b"
    r"(?![^?]*\?)",  # a question ("is car 2 facing the wrong way?") changes nothing
    re.I,
)
# "make it a little transparent": a step, as "a bit more transparent"
SLIGHTLY_TRANSPARENT = r"\b(?:a (?:little )?bit|a little|slightly|somewhat|a touch)\s+(?:transparent|faded)\b"
# "increase the transparency of car 2", "lower car 3's opacity" (a change; "... to 30 %" is a level)
OPACITY_CHANGE = (
    r"\b(?:increase|raise|boost|decrease|reduce|lower|drop)\s+(?:\S+\s+){0,2}?(?:transparency|opacity)\b"
)
PLURAL_RE = re.compile(
    r"\bboth\b|\bthe\s+(?:[a-z]+\s+)?(?:sedans|hatchbacks|suvs|vans|pickups|trucks|buses|jeeps|lorries|coaches|ones"
    r"|taxis|cabs)\b|\bthe\s+[a-z]+\s+(?:cars|vehicles|partners)\b"
    r"|\b(?:every|each|all)\s+(?:the\s+)?[a-z]+"  # "every truck", "all silver cars"
)
# where a partner is, as seen from the ego: "the nearest truck", "the car in front of us", "the one
# on the left" ("30 m ahead", "to the left" are offsets, not descriptions)
_PICKED = rf"\b(?:one|{VEHICLE})s?\s+(?:(?:directly|straight|right|just)\s+)?"  # "the car (straight) ahead"
FRONT_RE = re.compile(
    r"\bin front\b(?!\s+of\s+(?:the\s+)?(?:car|partner|truck|van|bus|building))|\bahead of us\b"
    rf"|{_PICKED}ahead\b(?!\s+of\b)"
)
BEHIND_US_RE = re.compile(
    rf"\bbehind\s+(?:us|me|the ego|our car)\b|{_PICKED}behind\b(?!\s+(?:the|a|it|car)\b)"
)
SIDE_WORD_RE = re.compile(r"\bon\s+(?:the|our|my)\s+(left|right)\b")
MARGIN_M = 1.0  # a partner this close to the ego's axis is neither left nor right of it
LANE_HALF_WIDTH_M = 2.0  # "straight ahead": a partner this close to the ego's axis
NEAREST_RE = re.compile(r"\b(nearest|closest|farthest|furthest)\b")
# "one of the trucks", "either van": one partner among those described, not all of them
ONE_OF_RE = re.compile(rf"\b(?:one|either)\s+of\b|\beither\b|\b(?:an?|one)\s+(?:[a-z]+\s+)?{VEHICLE}\b")
# hiding a partner from the picture (it stays in the scene) and drawing it again; "hidden" is
# something else: behind a building
_PICTURE = r"(?:the\s+)?(?:picture|image|panorama|view|render(?:ing)?|composite)\b"
HIDE_RE = (
    r"\b(?:hide|conceal)\b|\binvisible\b"
    r"|\b(?:don't|do not|stop|no longer)\s+(?:draw|show|display|render)(?:ing)?\b"
    r"|\b(?:don't|do not)\s+(?:want|need|wish|like)\s+to\s+see\b"
    rf"|\b(?:from|out of)\s+{_PICTURE}"
    rf"|\b(?:remove|take|drop|get rid of|leave)\b.*\bin\s+{_PICTURE}"
)
SHOW_AGAIN_RE = (
    r"\bunhide\b|\bstop hiding\b|\brestore\b|\b(?:show|draw|display|render)(?:ing)?\b.*\bagain\b|\bvisible\b"
    r"|\b(?:bring|put)\s+(?:\S+\s+){0,3}?back\b"
)
HIDDEN_WORD = r"\b(?:hidden|occluded)\b"
HIDDEN_RE = re.compile(HIDDEN_WORD + r"|\bbehind\s+(?:the\s+|a\s+)?(?:buildings?|walls?|houses?)\b")
# what a yes/no question about a partner asks, first match wins ("is car 3 red?": its colour)
YES_NO_TOPICS = (
    ("heading", re.compile(r"\bfac(?:e|es|ing)\b|\bheading\b|\bpointing\b|\boncoming\b|\boriented\b")),
    (
        "where",
        re.compile(r"\bon (?:the|our|my) (?:left|right)\b|\bahead\b|\bin front\b|\bbehind (?:us|me)\b"),
    ),
    ("state", re.compile(HIDDEN_WORD + r"|\bbehind\b")),
    ("see_through", re.compile(r"\bsee[- ]?through\b|\bthrough\b|\bx-?ray")),
    ("boxed", re.compile(r"\bboxed\b|\bin a box\b")),
    ("camera", re.compile(r"\bcamera\b")),
    ("view", re.compile(r"\bin view\b|\bvisible\b|\bseen\b|\bin (?:the )?picture\b|\bon (?:the )?screen\b")),
)
# what asks to see a partner through what hides it
THROUGH_OCCLUDERS = (
    r"through\s+(?:the\s+|a\s+)?(?:buildings?|walls?|occluders?|obstacles?|houses?)|x-?ray"
    r"|behind\s+(?:the\s+)?buildings?"
)
# "hide the see-through ones", "paint the transparent cars red": the partners in that state
_ANY_PARTNERS = r"(?:ones?|cars?|partners?|vehicles?)"
STATE_DESCRIBED_RE = re.compile(
    rf"\bthe\s+(?:see[- ]?through|x-?rayed|(?P<faded>transparent|faded))\s+{_ANY_PARTNERS}\b"
    rf"|\bthe\s+{_ANY_PARTNERS}\s+(?:shown|seen)\s+through\s+(?:the\s+)?buildings?\b",
    re.I,
)
# "hide / remove / paint the car behind the building": which car, no wish to see it through
BEHIND_AS_DESCRIPTION_RE = re.compile(
    r"^(?!.*\b(?:show|see|reveal|display|draw|through|x-?ray|see[- ]?through)\b)"
    r".*\b(?:hide|remove|delete|paint|colou?r|make|box|mark|move|turn|rotate|use)\b.*\bbehind\s+(?:the\s+|a\s+)?buildings?\b"
)
# "which cars are silver?", "which one is closest?", "what partners are in view?"
WHICH_RE = re.compile(
    r"^\s*(?:which|what)\s+(?:of\s+the\s+)?(?:(?:cars?|partners?|vehicles?|ones?)\s+)?(?:is|are)\s+"
    r"(?:the\s+)?(?P<what>.+)$"
)
# "which cars face us?", "how many partners are facing north?"
WHICH_WAY_RE = re.compile(
    r"^\s*(?:which|what|(?P<how_many>how\s+many))\s+(?:of\s+the\s+)?(?:cars?|partners?|vehicles?|ones?)\s+"
    r"(?:are\s+)?(?P<what>(?:fac|head|point|oncoming|oriented|turned)\w*\b.*)$"
)
# "which cars use the milk truck model?", "which ones have a model?"
WHICH_VERB_RE = re.compile(
    r"^\s*(?:which|what)\s+(?:of\s+the\s+)?(?:cars?|partners?|vehicles?|ones?)\s+"
    r"(?P<what>(?:use|uses|have|has|are\s+drawn|is\s+drawn)\b.*)$"
)
# "how many cars are behind us?", "how many partners are silver?"
HOW_MANY_RE = re.compile(
    r"^\s*(?P<how_many>how\s+many)\s+(?:(?:of\s+the\s+)?(?P<such>[a-z]+\s+)?(?:cars?|partners?|vehicles?|ones?)\s+)?"
    r"(?:are|is)\s+(?:there\s+)?(?P<what>.+)$"
)
CAN_SEE_RE = re.compile(r"\b(?:can|do)\s+(?:i|we|you)\s+see\b(?!\s+(?:\w+\s+)?through\b)")
"""'how many cars can I see?', 'which ones do we see?': asked as 'are in view'."""
DESCRIPTION_RE = re.compile(
    r"\b(?:the|both|either|an?|one|every|each|all(?:\s+the)?)\s+(?:other\s+)?(?!of\b)([a-z]+)(?:\s+([a-z]+))?"
)
_NO_BOX = rf"(?:{_NEGATION}\s+box\b|without\s+(?:a\s+|the\s+)?box\b|no\s+box\b)"
NO_BOX_RE = re.compile(rf"\b{_NO_BOX}")  # "add car 14 at ... without a box"
NO_BOX_CLAUSE_RE = re.compile(rf"{_LEAD_IN}{_NO_BOX}")  # "..., but don't box it"
ONLY_SHOW_RE = re.compile(
    r"\b(?:only|just)\s+(?:show|draw|display)\b|\b(?:show|draw|display)\s+(?:me\s+)?(?:only|just)\b"
)
# one model for one partner, of several in a command ("use the milk truck model for the van and the
# sedan model for the hatchback")
MODEL_PAIR_RE = re.compile(
    r"(?:^|\band\b|,)\s*(?:(?:please\s+)?(?:use|put|give|choose|pick|apply)\s+)?(?:the\s+|a\s+|an\s+)?"
    r"(?P<model>[a-z][a-z ]*?)\s+(?:model|asset|mesh)\s+(?:for|on)\s+"
    r"(?P<target>(?:the\s+)?[a-z]+(?:\s+#?\d+)?(?:\s+(?!and\b)[a-z]+)?)(?=\s*(?:,|\band\b|[.!]|$))"
)
POSITION_RE = re.compile(
    r"^\s*what(?:'?s| is)\s+(?:the\s+)?(?:(?P<who>.+?)'s\s+(?:position|location|place)"
    r"|(?:position|location|place)\s+of\s+(?P<of>.+?))\W*$",
    re.I,
)
OPACITY_OF_RE = re.compile(r"^\s*what(?:'?s| is)\s+(?P<who>.+?)'s\s+(?:opacity|transparency)\W*$", re.I)
HEADING_OF_RE = re.compile(
    r"^\s*what(?:'?s| is)\s+(?P<who>.+?)'s\s+(?:heading|direction|orientation)\W*$", re.I
)
MODEL_OF_RE = re.compile(
    r"^\s*what(?:'?s| is)\s+(?:the\s+)?(?:3d\s+)?model\s+(?:of|for)\s+(?P<who>.+?)\W*$", re.I
)
ASKED_AS = (  # a question about one of a partner's values, in the wording its reader takes
    (POSITION_RE, "where is {}?"),  # "what is car 9's position?", "what's the location of the van?"
    (OPACITY_OF_RE, "how transparent is {}?"),  # "what is car 4's opacity?"
    (MODEL_OF_RE, "what model does {} use?"),  # "what is the model of car 2?"
    (HEADING_OF_RE, "which way is {} facing?"),  # "what's car 1's heading?"
)
# "what did you just do?", "what was the last change?"
LAST_CHANGE_ASKED_RE = re.compile(
    r"\s*what\s+(?:did\s+you\s+(?:just\s+)?(?:do|change)|have\s+you\s+(?:just\s+)?(?:done|changed)"
    r"|was\s+(?:the\s+|your\s+)?last\s+(?:change|step|thing\s+you\s+did)|(?:has\s+|just\s+)?changed)"
    r"(?:\s+(?:just\s+now|last|now))?\s*\?*\s*",
    re.I,
)
UNBOX_RE = re.compile(r"\bunbox\b|\b(?:remove|delete|drop|take off|clear)\s+(?:the\s+|its\s+)?box(?:es)?\b")
VIDEO_LIMIT_RE = re.compile(r"\b(?:only|except|without|leave out|leaving out|but not|excluding)\b")
POSSIBLE_RE = re.compile(
    r"^\s*(?:is it possible to|is there a way to|would it be possible to|could it be possible to)\s+", re.I
)
# "what colour is car 2? make it red": a question, then a command about what it asked
QUESTION_THEN_COMMAND_RE = re.compile(r"(?P<question>[^?]+\?)\s+(?P<command>\S.*)$", re.S)
EXTREME_RE = re.compile(
    r"^\s*(?:what|which)(?:'?s| is)\s+the\s+(?P<what>(?:nearest|closest|farthest|furthest)\b.*)$"
)
KIND_ASKED_RE = re.compile(r"\ban?\s+([a-z]+)\W*$")
# "hide 4", "box 3": a partner's number after a verb that takes a partner (not "move 5 m")
_NOT_A_COUNT = (
    r"(?!\s+(?:of|copies|times|more|others?)\b|\s+(?!pls\b|thanks\b|is\b|was\b|this\b)[a-z]{2,}s\b)"
)
BARE_NUMBER_RE = re.compile(
    r"(\b(?:hide|unhide|show|mark|box|remove|delete|make|paint|colou?r|recolou?r|move|shift|turn|rotate|spin"
    r"|flip)|^\s*)\s*(?:number\s+)?#?(\d+)\b"
    rf"{_NOT_A_UNIT}{_NOT_A_COUNT}(?!\s*(?:left|right|clockwise|anti|counter|ccw|cw)\b)",
    re.I,
)
NEXT_BARE_NUMBER_RE = re.compile(
    rf"(\band|,)\s+#?(\d+)\b{_NOT_A_UNIT}{_NOT_A_COUNT}", re.I
)  # "make 2 red and 3 blue"
COUNT_RE = re.compile(r"\bthe\s+(?:\d+|two|three|four|five|six)\s+(?=[a-z])", re.I)  # "hide the 2 trucks"
# "hide car 1, actually no, hide car 3": what comes after is what is meant
# "car 3 should be orange": what a partner should be, a paint job (or another change) without a verb
SHOULD_BE_RE = re.compile(
    rf"(?P<who>(?:{VEHICLE}\s*(?:#\s*)?\d+|the\s+[a-z]+)(?:\s*(?:,|and)\s*(?:{VEHICLE}\s*)?#?\d+)*)"
    r"\s+(?:should|must|needs?\s+to|has\s+to|ought\s+to)\s+be\s+(?P<what>.+?)[.!]*",
    re.I,
)
# "not car 4", "except the suv", "but not the black truck": the last change, leaving those out
LEFT_OUT_RE = re.compile(
    r"\s*(?:(?:no|oh|oops|sorry|wait|actually)[,!.]*\s+)*"
    r"(?:not|except(?:\s+for)?|but\s+not|excluding|leave\s+out|apart\s+from|skip)\s+(?P<who>.+?)"
    r"(?:[,\s]+(?:please|though))?\s*[.!]*",
    re.I,
)
SECOND_THOUGHT_RE = re.compile(
    r"[,;.]?\s*\b(?:actually\s+no|no\s+wait|wait\s+no|no\s+sorry|sorry\s+no|on second thought|actually|no)"
    rf"[,!.]\s+(?=(?:please\s+)?(?!don't|do not|never){COMMAND_VERB}\b)",
    re.I,
)
NEW_COMMAND_RE = re.compile(rf"\s*(?:please\s+)?(?!make\s+(?:it|that|this)\b){COMMAND_VERB}\s+\S", re.I)
MIN_OPACITY = 0.05  # the renderer's least (a partner at 0 would be gone: that is "hide")
# what makes a question about the partners more than "which partners are there?"
SPECIFIC_QUESTION_RE = re.compile(
    r"\b(?:within|nearer|closer|farther|further|than|between|apart|size|big|long|wide|tall|distance"
    r"|camera|sees?|or)\b"
)
# "another one", "one more", "a second one", "the same again": a partner like the last one
SAME_AGAIN_RE = re.compile(
    r"(?:an?\s+)?(?:another|one more|(?:a\s+)?second|the same)"
    r"(?:\s+(?:one|again|of (?:those|them|these)|kind))*"
)
GENERIC_WORDS = ("partner", "car", "vehicle", "one", "partner car", "new partner", "new car")
# "make car 1 red, I mean car 3", "hide car 2 and car 3, no, just car 3", "paint car 1 red, no, car 2 blue"
OTHER_PARTNER_RE = re.compile(
    r"^(?P<head>.+?\d.*?)[,;]\s*(?:sorry|no|i mean|i meant|actually|make that|rather)[,!]?\s+"
    rf"(?:just\s+|only\s+)?(?P<target>{VEHICLE}\s*(?:#\s*)?\d+)(?P<rest>\s+[a-z]+)?\s*[.!]*$",
    re.I,
)
CANCELLED_AT_END_RE = re.compile(r"[,;]\s*(?:wait[,!.]?\s*)?no(?:\s+wait)?[.!]*\s*$", re.I)
THE_TYPO_RE = re.compile(r"\b(?:teh|hte|th)\b", re.I)
OTHER_VEHICLES = (
    "motorbike",
    "motorcycle",
    "bike",
    "bicycle",
    "scooter",
    "tractor",
    "ambulance",
    "tram",
    "train",
)
# a partner named by what no partner here is ("the motorbike", "the big one"): not 'it'
UNFIT_RE = re.compile(
    r"\bthe\s+(?!other\b|same\b|last\b|next\b|new\b|nearest\b|closest\b|farthest\b|furthest\b)[a-z]+\s+one\b"
    rf"|\bthe\s+(?:{'|'.join(OTHER_VEHICLES)})s?\b"
)
# a plural the planner cannot read ("the ones on fire", "the broken ones", "the two-wheelers"):
# never the partners talked about last
UNREAD_PLURAL_RE = re.compile(
    r"\bthe\s+(?!(?:other|same|last|next|new|nearest|closest|farthest|furthest|both|cars|partners|vehicles)\b)"
    r"(?:(?:[a-z-]+\s+){1,2}?ones\b"  # "the broken ones"
    r"|ones\s+(?:on\s+fire|(?:that|which|who|with|without)\b(?!\s+(?:you|we|i)\b)[a-z ]*[a-z])"  # "on fire"
    r"|[a-z]+-[a-z]+s\b)"  # "the two-wheelers"
)
ORDINAL_WORDS = (
    "first",
    "second",
    "third",
    "fourth",
    "fifth",
    "sixth",
    "1st",
    "2nd",
    "3rd",
    "4th",
    "5th",
    "6th",
)
# answers to 'which partner?' that pick among the partners it offered
EVERY_OFFERED_RE = re.compile(
    r"(?:(?:both|all|each|every one|all of them|both of them|all (?:two|three|four|five|six))"
    r"(?: of them| please)?|the two|the three)[.!]?"
)
ANSWER_ORDINAL_RE = re.compile(rf"(?:the\s+)?({'|'.join(ORDINAL_WORDS)}|last)(?:\s+(?:one|{VEHICLE}))?[.!]?")
ORDINAL_RE = re.compile(
    rf"\b(?:first|second|third|fourth|fifth|sixth|last|1st|2nd|3rd|4th|5th)\s+(?:one|{VEHICLE})\b"
)
# the whole command re-aims the last change: "hmm, car 3 instead", "actually, the black truck"
CORRECTION_RE = re.compile(
    r"\s*(?:(?:hmm+|oh|oops|sorry|well|um+|uh+|ah|wait|ok|okay|no|nope|actually|rather|i meant|i mean"
    r"|make that|just|only)[,!.]*\s+)*"
    rf"(?:{VEHICLE}s?\s*(?:#\s*)?\d+|#\d+|the\s+(?:other\s+)?[a-z]+(?:\s+[a-z]+)?)"
    r"(?:[,\s]+(?:instead|rather|actually|please|then))*\s*[.!]*\s*",
    re.I,
)
CORRECTING_WORD = re.compile(
    r"\b(?:no|nope|actually|rather|instead|meant|mean|sorry|oops|wait|hmm+|make that|just|only)\b"
)
# the last change again, for one more partner: "and car 4 too", "also the van", "same for car 3"
ALSO_RE = re.compile(
    r"\s*(?:(?:and|also|plus|now|ok|okay)[,]?\s+)*(?:(?:do\s+)?(?:the\s+)?same\s+(?:for|with|to)\s+)?"
    rf"(?:{VEHICLE}s?\s*(?:#\s*)?\d+(?:\s*(?:,\s*and|,|and|&)\s*(?:{VEHICLE}\s*)?#?\d+)*|#\d+"
    r"|the\s+(?:other\s+)?[a-z]+(?:\s+[a-z]+)?)"
    r"(?:[,\s]+(?:too|as well|also|please))*\s*[.!]*\s*",
    re.I,
)
# the last change once more: "again", "do it again", "once more", "even more"
REPEAT_RE = re.compile(
    r"\s*(?:(?:and|now|ok|okay|please|yes|yeah)[,!]?\s+)*"
    r"(?:(?:do\s+(?:it|that|this)\s+|that\s+)?again|once\s+more|one\s+more\s+time"
    r"|(?:even|a\s+bit|a\s+little|some)\s+more|more)"
    r"(?:[,\s]+please)?[.!]*\s*",
    re.I,
)
# the instructions of steps that add up (a move, a turn by degrees, an opacity step): what "again" repeats
STEP_INSTRUCTION_RE = re.compile(
    r"(?:Move partner \S+ (?:by|\S+ m (?:closer|further))|Turn partner \S+ by|Make partner \S+ more)\b"
)
ONLY_RE = re.compile(r"\b(?:just|only)\b")
ALSO_WORD = re.compile(r"\b(?:also|too|as well|same)\b")
# a colour with no verb and no partner corrects or repeats a colour change: "no, blue", "blue
# instead", "I meant yellow", "not red, blue", "black please"
BARE_COLOUR_RE = re.compile(
    r"\s*(?P<lead>(?:(?:no|nope|actually|sorry|oops|hmm+|wait|ok|okay|rather|i meant|i mean"
    r"|make (?:that|it)|change (?:that|it) to|not\s+[a-z]+(?:\s+[a-z]+)?)[,!.]*\s+)*)(?:in\s+)?"
    r"(?P<colour>#[0-9a-f]{6}|[a-z]+(?:\s+(?!instead|rather|actually|please|then)[a-z]+)?)"
    r"(?P<tail>(?:[,\s]+(?:instead|rather|actually|please|then))*)\s*[.!]*\s*",
    re.I,
)
# partners and their colours with no verb: "car 1 yellow, car 3 black"
PARTNER_COLOUR = (  # a partner, and its colour unless it shares the next one's ("car 2 and car 4 blue")
    rf"(?:{VEHICLE}\s*(?:#\s*)?\d+|#\d+)(?:\s+(?:in\s+|to\s+)?(?!and\b)"
    r"(#[0-9a-f]{6}|[a-z]+(?:\s+(?!and\b|please\b)[a-z]+)?))?"
)
PARTNER_COLOUR_RE = re.compile(PARTNER_COLOUR, re.I)
PARTNER_LAST_RE = re.compile(rf"(?:{VEHICLE}s?\s*(?:#\s*)?\d+|#\d+)\s*$", re.I)
PAIR_BOUNDARY_RE = re.compile(rf"\s*(?:,\s*and|,|\band\b)\s+(?=(?:{VEHICLE}\s*(?:#\s*)?\d+|#\d+)\s)", re.I)
COLOUR_LIST_RE = re.compile(
    rf"\s*{PARTNER_COLOUR}(?:\s*(?:,\s*and|,|;|and|&)\s*{PARTNER_COLOUR})*(?:[,\s]+please)?\s*[.!]*\s*",
    re.I,
)
_SUBJECT = r"(?:it|him|her|them|car\s*#?\d+|#\d+)"
_TO_END = r"\s*[.!]*$"
_NOT_A_DEGREE = r"(?!(?:tiny\s+)?(?:bit|little|touch|tad|lot)\b)"  # "make it a bit more ...": no model
MODEL_PHRASES = tuple(
    re.compile(pattern)
    for pattern in (
        r"\b(?:use|try|pick|choose|take)\s+(?:the\s+|a\s+|an\s+)?(.+?)\s+(?:model|asset|mesh)\b",
        rf"\bgive\s+(?:{_SUBJECT}|(?:the|both|all)\s+(?:[a-z]+\s+)?[a-z]+?)\s+(?:the\s+|a\s+|an\s+)?(.+?)\s+(?:model|asset|mesh)\b",
        # "change car 3's model to a bus", "swap the model of car 4 for a van"
        rf"\b(?:model|asset|mesh)\s+(?:of\s+{_SUBJECT}\s+)?(?:to|for|with)"
        rf"\s+(?:a|an|the)\s+([a-z][a-z ]*?){_TO_END}",
        rf"\blooks?\s+like\s+(?:a|an|the)\s+([a-z][a-z ]*?){_TO_END}",
        r"\b(?:put|apply|want|need|prefer)\s+(?:the\s+|a\s+|an\s+)?(.+?)\s+(?:model|asset|mesh)\b",
        rf"\b(?:switch|change|turn)\s+{_SUBJECT}\s+(?:to|into)"
        rf"\s+(?:a|an|the)\s+([a-z][a-z ]*?)(?:\s+model)?{_TO_END}",
        rf"\bshould\s+be\s+(?:a|an)\s+([a-z][a-z ]*?)(?:\s+model)?{_TO_END}",
        rf"\b(?:render|draw|show)\s+{_SUBJECT}\s+as\s+(?:a|an|the)\s+([a-z][a-z ]*?){_TO_END}",
        rf"\b(?:use|try|pick|choose)\s+(?:the\s+|a\s+|an\s+)([a-z][a-z ]*?)\s+(?:for|on)\s+"
        rf"(?:{_SUBJECT}|{VEHICLE}\s*(?:#\s*)?\d+|(?:the|both|all|all the|every)\s+[a-z ]+?){_TO_END}",
        # "make it a bit more see-through" is a degree, not a model
        rf"\b(?:make {_SUBJECT}|turn {_SUBJECT} into|replace {_SUBJECT} with|swap (?:it )?for)"
        rf"\s+(?:a|an|the)\s+{_NOT_A_DEGREE}"
        rf"([a-z][a-z ]*?)(?:\s+model)?{_TO_END}",
        # "make the black truck a bus" (one partner by description; "the van and the truck" is two)
        r"\bmake the\s+(?:(?!and\b)[a-z]+\s+)?(?!and\b)[a-z]+"
        rf"\s+(?:a|an)\s+{_NOT_A_DEGREE}"
        rf"([a-z][a-z ]*?)(?:\s+model)?{_TO_END}",
    )
)
ALL_RE = re.compile(
    r"\b(all|every|each)\b\s*(?:the\s+)?(?:partners?|cars?|vehicles?|of them)|\bthem all\b"
    r"|\beverything\b|\beveryone\b|\beverybody\b|\b(?:for|on|to)\s+(?:them\s+)?all\b(?!\s+(?:but|except)\b)"
    r"(?!\s+(?!(?:the|of|partners?|cars?|vehicles?|please|pls)\b)[a-z]{3,})"  # "for all trucks": a kind
    # "hide all", "colour all red" (not "make all trucks red": that is a description)
    r"|\b(?:hide|unhide|show|box|mark|remove|delete|colou?r|paint|make)\s+all\b(?=\s*(?:[a-z]+\s*)?[.!?]*\s*$)",
    re.I,
)
# how users name a method: "with udis", "using calibration", "the sv-udis method"
METHOD_WORDS = {
    "svudis": r"sv-?udis|udis",
    "calibrated": r"calibrated|calibration",
    "homography": r"homograph(?:y|ies)",
    "identity": r"identity",
    "mesh": r"mesh",
}
CATEGORY_WORDS = (
    "sedan",
    "hatchback",
    "suv",
    "van",
    "pickup",
    "truck",
    "bus",
    "jeep",
    "car",
    "lorry",
    "coach",
    "taxi",
    "cab",
    # kinds the bundled bank has no 3D model for: placed, marked and boxed, drawn as their box
    "motorbike",
    "motorcycle",
    "scooter",
    "moped",
    "bicycle",
)
KIND_WORD = (
    "(?:"
    + "|".join(
        form
        for word in CATEGORY_WORDS
        if word != "car"
        for form in ((word, word[:-1] + "ie") if word.endswith("y") else (word,))
    )
    + ")"
)
"""A kind of partner, the start of its name with any plural ending ('vans', 'buses', 'lorries')."""
# "which trucks are silver?", "what vans are behind us?"
WHICH_KIND_RE = re.compile(rf"^\s*(?:which|what)\s+(?P<what>{KIND_WORD}\w*\s+(?:is|are)\s+.+)$")
# "how many trucks are there?", "how many red vans do we have?"
HOW_MANY_KIND_RE = re.compile(
    rf"^\s*(?P<how_many>how\s+many)\s+(?P<what>(?:[a-z]+\s+)?{KIND_WORD}\w*)\s+"
    r"(?:are\s+there|do\s+we\s+have|are\s+in\s+the\s+(?:scene|picture))\b"
)

AGENT_BY_TOOL = {
    "plan_tasks": "task_management",
    "stitch_surround_view": "background_stitching",
    "place_partner_gps": "relative_pose",
    "measure_box": "perspective",
    "choose_asset": "asset_management",
    "compute_view": "view_change",
    "set_render_style": "foreground_rendering",
}

HELP = (
    "I can stitch a rig ('stitch the surround view from the sample street'), place partners by GPS "
    "or by offset ('add a white sedan 30 m ahead and 5 m to the left'), load a partners file, box "
    "them, choose their 3D model and colour, show them through buildings, move them ('move car 3 5 m "
    "forward') or turn them ('turn it around'), hide them from the picture and show them again, "
    "remove them, and undo/redo."
)


# ---------------------------------------------------------------------------- small helpers


def _num(text: str) -> float:
    value = float(text)
    return int(value) if value.is_integer() else value


def _fmt(value: float) -> str:
    """A number as the user wrote it (no rounding): 39.95712 stays 39.95712, 92.0 becomes 92."""
    number = float(value)
    return str(int(number)) if number.is_integer() else repr(number)


def parse_context(messages: Sequence[BaseMessage]) -> dict:
    for message in messages:
        if isinstance(message, SystemMessage):
            found = CONTEXT_RE.search(str(message.content))
            if found:
                try:
                    return json.loads(found.group(1))
                except json.JSONDecodeError:
                    return {}
    return {}


def digits_for_words(text: str) -> str:
    """'car two' -> 'car 2', 'cars one and five' -> 'cars 1 and 5': a partner's number written as a
    word, up to twenty."""
    text = NUMBER_WORD_RE.sub(lambda m: m.group(1) + str(NUMBER_WORDS.index(m.group(2).lower())), text)
    while (found := NEXT_NUMBER_WORD_RE.search(text)) is not None:  # the rest of a list or a range
        digit = str(NUMBER_WORDS.index(found.group(2).lower()))
        text = text[: found.start(2)] + digit + text[found.end(2) :]
    return text


def _word_number(words: str) -> int:
    tens, _, unit = words.lower().replace("-", " ").partition(" ")
    if tens in _TENS:
        return 10 * (_TENS.index(tens) + 2) + (NUMBER_WORDS.index(unit) if unit else 0)
    return NUMBER_WORDS.index(tens)


FURTHER_WAY_RE = re.compile(
    r"\b(?:further|farther)\s+"
    r"(?=(?:back|backwards?|forwards?|ahead|behind|to the left|to the right|left|right)\b)",
    re.I,
)


def metric_distances(text: str) -> str:
    """Distances in digits and metres: 'ten metres' -> '10 metres', '30 feet' -> '9.1 m', '0.5 km' ->
    '500 m', '1,200 m' -> '1200 m', '2,5 m' -> '2.5 m'; angles and shares in digits ('forty five
    degrees' -> '45 degrees', 'fifty percent' -> '50 percent')."""
    text = FURTHER_WAY_RE.sub("", text)  # "5 m further back" is 5 m back, not 5 m further away
    text = re.sub(r"\bhalf an?\s+(?:metre|meter)\b", "0.5 m", text, flags=re.I)
    text = re.sub(r"\b(?:a|one)\s+(?:metre|meter)\b", "1 m", text, flags=re.I)
    text = re.sub(
        rf"\b(?:a|one)\s+hundred(?=\s+{_ANY_LENGTH}\b)",
        "100",
        text,
        flags=re.I,
    )
    text = re.sub(r"\b(?:a|one)\s+hundred\s+(?:and\s+)?eighty(?=\s+deg)", "180", text, flags=re.I)
    text = DISTANCE_WORDS_RE.sub(lambda m: str(_word_number(m.group(1))), text)
    text = THOUSANDS_RE.sub(lambda m: m.group(0).replace(",", ""), text)
    text = DECIMAL_COMMA_RE.sub(r"\1.\2", text)
    text = EXPONENT_RE.sub(lambda m: _fmt(float(m.group(1))), text)
    text = METRIC_RE.sub(
        lambda m: f"{_fmt(round(float(m.group(1)) * METRES_PER_METRIC[m.group(2)[0].lower()], 3))} m", text
    )
    return IMPERIAL_RE.sub(
        lambda m: f"{_fmt(round(float(m.group(1)) * METRES_PER[m.group(2)[0].lower()], 1))} m", text
    )


def id_mentions(text: str) -> list[tuple[str, int]]:
    """Each partner id the text names, with where its mention starts, in order ("cars 3 and 5",
    "car 2, 3 and 4", "cars 1 through 3", "car two" included); a range is at most 20 ids."""
    text = digits_for_words(text)
    out: list[tuple[str, int]] = []
    for match in ID_RE.finditer(text):
        out.append((match.group(1) or match.group(2), match.start()))
        end = match.end()
        span = ID_RANGE_RE.match(text, end)
        if (
            span
            and span.group(0).strip().lower().startswith("to")
            and not re.match(r"\w+s\b", match.group(0))
        ):
            span = None  # "set opacity of car 2 to 5": a value; "cars 2 to 5" is a range
        if span and match.group(1) and 0 < int(span.group(1)) - int(match.group(1)) < 20:
            first, last = int(match.group(1)), int(span.group(1))
            out += [(str(i), span.start()) for i in range(first + 1, last + 1)]
            continue
        while (more := ID_LIST_RE.match(text, end)) is not None:
            out.append((more.group(1), more.start(1)))
            end = more.end()
    return out


def stitch_method(lowered: str) -> str:
    """The stitching method a command names ("with the mesh method", "using calibration"), else auto."""
    named = (
        m
        for m, words in METHOD_WORDS.items()
        if re.search(rf"(?<!without )(?<!not )\b(?:{words})\b", lowered)
    )
    return next(named, "auto")  # "without calibration": not that one


def explicit_ids(text: str) -> list[str]:
    return list(dict.fromkeys(ident for ident, _ in id_mentions(text)))


def find_colour(text: str) -> str | None:
    from chatstitch.asset_bank.selection import parse_colour

    named, _ = parse_colour(text)
    return None if named is None else named.name


def colour_phrase(phrase: str) -> str | None:
    """The colour ``phrase`` is, all of it ("dark blue", "#1e46c8"); None if any word is not colour."""
    from chatstitch.asset_bank.selection import parse_colour

    named, used = parse_colour(phrase)
    if named is None:
        return None
    return named.name if named.name.startswith("#") or len(used) == len(phrase.split()) else None


def last_colour(text: str) -> str | None:
    """The colour a command asks for: the last one named ("make the silver one white" -> white)."""
    from chatstitch.asset_bank.selection import parse_colour

    words = re.findall(r"#[0-9a-f]{6}|[a-z]+", text.lower())
    for j in range(len(words) - 1, -1, -1):
        named, used = parse_colour(words[j])
        if named is None or (j > 0 and words[j - 1] == "not"):  # "make it blue not red": blue
            continue
        if j > 0:
            pair, used_pair = parse_colour(f"{words[j - 1]} {words[j]}")
            if (
                pair is not None
                and len(used_pair) == 2
                or (pair is not None and words[j - 1] in ("dark", "light"))
            ):
                return pair.name
        return named.name
    return None


def colour_per_partner(text: str) -> dict[str, str]:
    """'make car 2 red and car 3 blue' -> {'2': 'red', '3': 'blue'}: each named partner gets the
    first colour from its mention on ('make cars 3 and 4 red': both red)."""
    text = digits_for_words(text)
    mentions = id_mentions(text)
    out: dict[str, str] = {}
    for index, (ident, start) in enumerate(mentions):
        for _, later in [*mentions[index + 1 :], ("", len(text))]:
            colour = last_colour(text[start:later])
            if colour is not None:
                out.setdefault(ident, colour)
                break
            start = later
    return out


def opacity_in_words(lowered: str) -> float | None:
    """An opacity named without 'opacity N': '50% transparent', '40 percent opaque', 'half
    transparent', 'fully opaque', 'solid again', 'make it transparent' (0.5); None if none."""
    if re.search(r"\b(?:more|less)\s+(?:transparent|see[- ]?through|opaque|solid)\b", lowered):
        return None  # a change, not a level
    if re.search(r"\b(?:don't|do not|never|not)\b", lowered):
        return None
    share = re.search(
        rf"({NUM})\s*(?:%|percent|per cent)\s*(transparent|see[- ]?through|opaque|opacity|solid)", lowered
    )
    if share:
        value = min(1.0, max(0.0, float(share.group(1)) / 100))
        return (
            round(1 - value, 3) if share.group(2) in ("transparent", "see-through", "see through") else value
        )
    if re.search(r"\bhalf[- ](?:transparent|see[- ]?through|opaque|opacity)\b", lowered):
        return 0.5
    if re.search(r"\b(?:fully|completely|totally)\s+(?:transparent|see[- ]?through)\b", lowered):
        return MIN_OPACITY
    if re.search(
        r"\b(?:fully|completely|totally)\s+(?:opaque|solid)\b|\bfull opacity\b"
        rf"|\b(?:make|set|turn)\s+(?:{_SUBJECT}|the\s+[a-z ]+?)\s+(?:opaque|solid)(?:\s+again)?\b",
        lowered,
    ):
        return 1.0
    if re.search(
        rf"\b(?:make|set|turn)\s+(?:{_SUBJECT}|the\s+[a-z ]+?)\s+(?:semi-?)?transparent\b",
        lowered,
    ):
        return 0.5
    return None


def model_phrase(lowered: str) -> re.Match | None:
    """The first wording that asks for a 3D model; its group 1 is the model's description.

    A description that only names a colour ("make it a dark green", "make car 2 the colour red")
    asks for a paint job, not a model."""
    from chatstitch.asset_bank.selection import parse_colour

    for pattern in MODEL_PHRASES:
        found = pattern.search(lowered)
        if found is None:
            continue
        words = re.findall(r"[a-z]+", found.group(1))
        plain = [w for w in words if w not in ("colour", "color", "shade", "dark", "light")]
        if plain and all(parse_colour(w)[0] is not None for w in plain):
            return None
        return found
    return None


def find_category(text: str) -> str | None:
    words = re.findall(r"[a-z]+", text.lower())
    for word in words:
        if word in CATEGORY_WORDS:
            return {
                "lorry": "truck",
                "coach": "bus",
                "taxi": "sedan",
                "cab": "sedan",
                "motorcycle": "motorbike",
                "moped": "scooter",
            }.get(word, word)
    return None


def gps_from(text: str) -> tuple[float, float] | None:
    match = _gps_match(text)
    if match is None:
        return None
    lat, lon = _num(match.group(1)), _num(match.group(3))
    if (match.group(2) or "").upper() == "S":
        lat = -abs(lat)
    if (match.group(4) or "").upper() == "W":
        lon = -abs(lon)
    return lat, lon


def description_after_gps(text: str) -> str:
    """'partner 12 is at 39.95715N 116.31065E, grey sedan, heading east' -> 'grey sedan': what the
    text says the partner is after its coordinates ('' when nothing)."""
    match = _gps_match(text)
    after = re.match(
        r"[\s,;:)]*(?:it'?s\s+|is\s+)?(?:an?\s+|the\s+)?([a-z][a-z ]*?)"
        r"\s*(?:[,;.:]|$|\b(?:heading|hdg|facing)\b|\d)",
        text[match.end() :] if match else "",
        re.I,
    )
    return kind_words(after.group(1).strip()) if after else ""


def kind_words(words: str) -> str:
    """``words`` if they say what a partner is ('red bus', 'yellow taxi'), else '' ('partner', 'lat',
    'sits')."""
    if words.lower() in GENERIC_WORDS:
        return ""
    return words if find_category(words) or find_colour(words) else ""


def _beside_number_and_place(text: str) -> str:
    """``text`` without its GPS position and its partners' numbers ('car 12')."""
    match = _gps_match(text)
    rest = text[: match.start()] + " " + text[match.end() :] if match else text
    return re.sub(rf"\b{VEHICLE}\s*(?:#\s*)?\d+\b", " ", rest, flags=re.I)


def kind_said(text: str) -> str:
    """The colour and kind a command gives a partner anywhere but in its number and its place ('a
    white van, car 12, sits at ...' -> 'white van'); '' when it gives none."""
    rest = _beside_number_and_place(text)
    category, colour = find_category(rest), find_colour(rest)
    return " ".join(w for w in (colour, category) if w and w != "car")


def partner_words(said: str, text: str) -> str:
    """What a new partner is ('red bus'): the words where its kind is said (``said``) if they name
    one, else the words after its coordinates, else what the command says anywhere; with the colour
    said apart ('a van 10 m behind us, silver', 'add one 20 m ahead, a yellow truck')."""
    words = kind_words(said.strip(" :,;")) or description_after_gps(text) or kind_said(text)
    colour = None if not words or find_colour(words) else find_colour(_beside_number_and_place(text))
    return f"{colour} {words}" if colour else words


def _gps_match(text: str) -> re.Match | None:
    match = GPS_AT_RE.search(text)
    if match is None:
        for candidate in GPS_DECIMALS_RE.finditer(text):
            lat_s, lon_s = candidate.group(1), candidate.group(3)
            if "." in lat_s and "." in lon_s and len(lat_s.split(".")[1]) >= 3:
                match = candidate
                break
    return match


COMPASS = {
    "north": 0,
    "north-north-east": 22.5,
    "north-east": 45,
    "northeast": 45,
    "east-north-east": 67.5,
    "east": 90,
    "east-south-east": 112.5,
    "south-east": 135,
    "southeast": 135,
    "south-south-east": 157.5,
    "south": 180,
    "south-south-west": 202.5,
    "south-west": 225,
    "southwest": 225,
    "west-south-west": 247.5,
    "west": 270,
    "west-north-west": 292.5,
    "north-west": 315,
    "northwest": 315,
    "north-north-west": 337.5,
    "nne": 22.5,
    "ne": 45,
    "ene": 67.5,
    "ese": 112.5,
    "se": 135,
    "sse": 157.5,
    "ssw": 202.5,
    "sw": 225,
    "wsw": 247.5,
    "wnw": 292.5,
    "nw": 315,
    "nnw": 337.5,
}
# "facing east", "point car 3 east", "turn car 2 to the north", "heading due south-west"
COMPASS_RE = re.compile(
    r"\b(?:(?:fac(?:e|es|ing)|heading|driving|going|point(?:s|ing)?|towards?)"
    r"|(?:turn|rotate|point|orient|face)\b(?:\s+[\w#']+){0,3}?)"
    r"\s+(?:to\s+|towards\s+)?(?:the\s+)?(?:due\s+)?("
    + "|".join(sorted(COMPASS, key=len, reverse=True))
    + r")\b",
    re.I,
)
# "45 degrees west of north" (315), "20° east of south" (160)
COMPASS_OFFSET_RE = re.compile(rf"({NUM})\s*(?:°|deg(?:rees?)?)?\s+(east|west)\s+of\s+(north|south)\b", re.I)
# "rotate car 4 to 90 degrees", "orient it to 45°": a heading
TURN_TO_DEGREES_RE = re.compile(
    rf"\b(?:turn|rotate|orient|point)\b[^.,;?]*?\bto\s+({NUM})(?![\d.])\s*(?:°|deg(?:rees?)?\b)"
    r"(?!\s*(?:to\s+)?(?:the\s+|our\s+|its\s+|my\s+)?(?:left|right|clockwise|anti|counter))",
    re.I,
)


def heading_from(text: str) -> float | None:
    """Degrees clockwise from north, in [0, 360): 'heading 92 degrees', '92° heading', 'facing
    east', 'heading -90' (270), '45 degrees west of north' (315), 'rotate it to 90 degrees'."""
    offset = COMPASS_OFFSET_RE.search(text)
    if offset is not None:
        degrees, side, base = float(offset.group(1)), offset.group(2).lower(), offset.group(3).lower()
        clockwise = (side == "east") == (base == "north")
        return _num(str(((0 if base == "north" else 180) + (degrees if clockwise else -degrees)) % 360))
    match = HEADING_RE.search(text) or TURN_TO_DEGREES_RE.search(text)
    if match is not None:
        return _num(str(float(next(g for g in match.groups() if g is not None)) % 360))
    compass = COMPASS_RE.search(text)
    return None if compass is None else COMPASS[compass.group(1).lower()]


_US = r"(?:us|me|our\s+car|the\s+ego(?:\s+car)?)"
_TURN_WORD = r"(?:fac(?:e|es|ing)|point(?:s|ing)?|turn(?:ed)?|rotate)"
FACING_WAYS = (  # (pattern, tool arguments or a function of the match, how instructions say it)
    (
        r"\bfac(?:e|es|ing)\s+(?:the\s+)?(?:other|opposite)\s+(?:way|direction)\b|\boncoming\b",
        {"yaw_deg": 180},
        "the opposite way to us",
    ),
    (
        r"\bfac(?:e|es|ing)\s+(?:the\s+)?same\s+(?:way|direction)\b",
        {"yaw_deg": 0},
        "the same way as us",
    ),
    (  # "facing 30 degrees to our left": from our heading (the yaw is anticlockwise)
        rf"\bfac(?:e|es|ing)\s+({NUM})\s*(?:°|deg(?:rees?)?)?\s+(?:to\s+)?(?:the\s+|our\s+|my\s+)?(left|right)\b",
        lambda m: {"yaw_deg": _num(m.group(1)) * (1 if m.group(2) == "left" else -1)},
        None,
    ),
    (
        r"\bfac(?:e|es|ing)\s+(?:to\s+)?(?:the\s+|our\s+|my\s+)?(left|right)\b",
        lambda m: {"yaw_deg": 90 if m.group(1) == "left" else -90},
        None,
    ),
    (
        rf"\b{_TURN_WORD}\b(?:\s+[\w#']+){{0,3}}?\s+away\b|\b(?:its|their)\s+back\s+to\s+{_US}",
        {"facing": "away"},
        "away from us",
    ),
    (
        rf"\bfac(?:e|es|ing)\b(?:\s+[\w#']+){{0,3}}?\s+(?:towards?\s+|at\s+)?{_US}(?![a-z])"
        rf"|\b{_TURN_WORD}\b(?:\s+[\w#']+){{0,3}}?\s+(?:towards?|at)\s+{_US}(?![a-z])"
        rf"|\b(?:driving|coming|heading)\s+towards\s+{_US}(?![a-z])",
        {"facing": "ego"},
        "us",
    ),
)


# "turn car 4 to face car 1", "... to face the building" (no way to turn a partner to a place)
FACE_ANOTHER_RE = re.compile(
    rf"\bfac(?:e|es|ing)\s+(?:towards?\s+)?(?:the\s+)?(?:{VEHICLE}\s*#?\d+|buildings?|[a-z]+\s+{VEHICLE}\b)"
    rf"|\bpoint\b.*\b(?:at|towards?)\s+(?:the\s+)?(?:{VEHICLE}\s*#?\d+|[a-z]+\s+{VEHICLE}\b)",
    re.I,
)
# "... to face car 1", "make the van face the black truck", "point car 3 at car 2": the partner faced
AT_ANOTHER_RE = re.compile(
    r"\b(?:fac(?:e|es|ing)\s+(?:towards?\s+)?|point(?:s|ed|ing)?\b.*?\b(?:at|towards?)\s+)"
    rf"(?P<other>(?:the\s+)?(?:(?!away\b|from\b|opposite\b|to\b)[a-z]+\s+){{0,2}}?{VEHICLE}(?:\s*(?:#\s*)?\d+)?)"
    r"\s*[.!?]*\s*$"
)
# "turn car 4 to face away from car 3": no tool turns a partner that way
AWAY_FROM_ANOTHER_RE = re.compile(
    rf"\bfac(?:e|es|ing)\s+(?:away\s+from|opposite(?:\s+to)?)\s+(?:the\s+)?(?:[a-z]+\s+){{0,2}}?{VEHICLE}\b"
    rf"|\b(?:back|backs)\s+to\s+(?:the\s+)?(?:[a-z]+\s+){{0,2}}?{VEHICLE}\b"
)
# "turn car 4 the same way as car 1": the partner whose way it takes
AS_ANOTHER_RE = re.compile(
    r"\bsame\s+(?:way|direction|heading)\s+as\s+(?!us\b|me\b|our\b|the\s+ego\b)"
    rf"(?P<other>(?:the\s+)?(?:[a-z]+\s+){{0,2}}?{VEHICLE}(?:\s*(?:#\s*)?\d+)?)\s*(?:does|is)?\s*[.!?]*\s*$"
)
# "does car 1 face north?", "car 3 is facing us, right?": asked, not told
FACING_ASKED_RE = re.compile(
    r"\s*(?:does|do|is|are|isn't|aren't|doesn't|don't|has|have)\b"
    r"|\s*(?:(?:please|can you|could you)\s+)?(?:tell me|check|let me know|i wonder|do you know|see)"
    r"\s+(?:if|whether)\b"
    r"|.*,\s*(?:right|correct|isn't it|yes)\s*\??\s*$"
    # "car 2 faces north?" (a request, "can you make it face north?", is no question)
    r"|(?!\s*(?:can|could|would|will|please|let's|lets)\b).*\?\s*$",
    re.I,
)


def yaw_words(yaw: float) -> str:
    """'the same way as us', 'the opposite way to us', '30 degrees to our left' (from our heading)."""
    yaw = wrap_deg_180(yaw)
    if yaw == 0:
        return "the same way as us"
    if abs(yaw) == 180:
        return "the opposite way to us"
    return f"{_fmt(abs(yaw))} degrees to our {'left' if yaw > 0 else 'right'}"


def facing_from(text: str) -> tuple[dict, str] | None:
    """(tool arguments, the words after 'facing') for the way a partner faces said against our car:
    'facing us', 'facing away', 'oncoming', 'facing the same way', 'facing 30 degrees to our left';
    None if not said."""
    lowered = text.lower()
    for pattern, args, words in FACING_WAYS:
        found = re.search(pattern, lowered)
        if found:
            made = args(found) if callable(args) else dict(args)
            return made, words or yaw_words(made["yaw_deg"])
    return None


def orientation_from(text: str) -> dict:
    """The orientation arguments of a placement or turn: its facing against our car if said, else its
    heading from north ({} if neither)."""
    facing = facing_from(text)
    if facing:
        return facing[0]
    heading = heading_from(text)
    return {} if heading is None else {"heading_deg": heading}


def orientation_words(text: str) -> str:
    """' with heading 90 degrees', ', facing us' or '': the orientation a placement's instruction says."""
    facing = facing_from(text)
    if facing:
        return f", facing {facing[1]}"
    heading = heading_from(text)
    return "" if heading is None else f" with heading {_fmt(heading)} degrees"


def size_from(text: str) -> dict[str, float]:
    match = SIZE3_RE.search(text)
    if match:
        return {
            "length_m": _num(match.group(1)),
            "width_m": _num(match.group(2)),
            "height_m": _num(match.group(3)),
        }
    out = {}
    for key, (named_first, named_after) in SIZE_WORD_RE.items():
        found = named_first.search(text) or named_after.search(text)
        if found:
            out[key] = _num(next(g for g in found.groups() if g is not None))
    return out


def _metres_and_way(text: str, after: re.Pattern, before: re.Pattern) -> tuple[float, str] | None:
    """('5 m ahead' by ``after``, else 'ahead 5 m' by ``before``) -> (5.0, 'ahead')."""
    if found := after.search(text):
        return float(found.group(1)), found.group(2).lower()
    if found := before.search(text):
        return float(found.group(2)), found.group(1).lower()
    return None


def offset_axes(text: str) -> tuple[float | None, float | None]:
    """(metres ahead, metres to the left) the text names; None for an axis it does not name."""
    ahead = _metres_and_way(text, AHEAD_RE, AHEAD_FIRST_RE)
    side = _metres_and_way(text, SIDE_RE, SIDE_FIRST_RE)
    if side is None and ahead is not None and (unitless := UNITLESS_SIDE_RE.search(text)):
        side = float(unitless.group(1)), unitless.group(2).lower()
    backwards = ahead is not None and ahead[1].startswith(("behind", "back", "to the rear"))
    ahead_m = None if ahead is None else -ahead[0] if backwards else ahead[0]
    left_m = None if side is None else side[0] if side[1] == "left" else -side[0]
    return ahead_m, left_m


def offset_from(text: str) -> tuple[float, float] | None:
    ahead_m, left_m = offset_axes(text)
    if ahead_m is None and left_m is None:
        return None
    return _num(ahead_m or 0.0), _num(left_m or 0.0)


PLACE_QUESTION_RE = re.compile(r"(?:How far|Where is it)\b")
"""The start of the planner's question back when a place was asked for without its metres."""
MOVE_QUESTION = (
    "How far, and which way? For example '5 m forward', '2 m to the left', '4 m closer' or 'to 20 m ahead'."
)
ADDED_NOWHERE_RE = re.compile(
    rf"\s*(?:please\s+)?(?:add|place|spawn|insert|create)\s+(?:an?|another|one more)\s+(?:[a-z]+\s+){{0,3}}?"
    rf"{VEHICLE}s?\s*[.!]?\s*"
)
"""A new partner with no place at all: 'add a white sedan'."""
WAY_RE = re.compile(
    r"(?:\b(?:to|on)\s+(?:the|our|my)\s+)?\b(?P<way>ahead|in front|behind|left|right|forwards?|backwards?"
    r"|back|closer|nearer|further away|farther away|towards?|away from|next to|beside|alongside)\b"
    r"(?:\s+(?:of\s+)?(?:us|me))?",
    re.I,
)
"""A way from our car ('ahead', 'to the left', 'behind us', 'closer'), with or without its metres."""
CANONICAL_WAY = {
    "in front": "ahead",
    "forwards": "forward",
    "backwards": "back",
    "left": "to the left",
    "right": "to the right",
    "nearer": "closer",
    "farther away": "further away",
    "toward": "closer",
    "towards": "closer",
    "away from": "further away",
}
SIDE_UNSAID = ("next to", "beside", "alongside")  # a distance alone does not say which side
AXIS_OF_WAY = {"left": "side", "right": "side", **dict.fromkeys(SIDE_UNSAID, "side")}
RADIAL_WORD_RE = re.compile(r"\b(?:closer|nearer|further|farther|towards?\s+us)\b|\bto\s+[-+\d]", re.I)


def ask_place(question: str) -> AIMessage:
    """Ask back how far and which way (an interrupt); the answer completes the command
    (:func:`with_place`)."""
    return _answer("ask_user", {"question": question, "options": []})


BARE_DISTANCE_RE = re.compile(
    r"\W*(?:(?:no|nope|actually|sorry|oops|hmm|i\s+meant|i\s+mean|make\s+(?:it|that)|rather)[,!]?\s+)+"
    rf"(?:more\s+like\s+|about\s+)?(?P<length>{NUM})\s*{LENGTH_UNIT}"
    r"(?:\s+(?P<way>ahead|behind|back|forward|to\s+the\s+left|to\s+the\s+right|left|right))?"
    r"(?:\s*,?\s*(?:instead|not\s+[-+\d.]+\s*(?:m|metres|meters)?))?\s*[.!]*\s*",
    re.I,
)
"""A distance alone after a correcting word: 'no, 30 m', 'actually 25 m ahead', 'sorry, 3 m to the left'."""
TASK_LENGTH_RE = re.compile(rf"({NUM}) m (?:ahead|behind|to the left|to the right|closer|further away)\b")
"""A length in a Relative Pose instruction the planner wrote."""
OFFSET_TASK_RE = (
    re.compile(  # the distances of a placement or move the planner wrote (either axis may be left out)
        rf"(?P<ahead>{NUM}) m (?P<back>ahead|behind)(?: and (?P<left>{NUM}) m to the (?P<side>left|right))?"
        rf"|(?P<left_only>{NUM}) m to the (?P<side_only>left|right)"
        rf"|(?P<length>{NUM}) m (?P<radial>closer|further away)"
    )
)


def with_place(command: str, answer: str) -> str | None:
    """The command the planner asked 'How far, and which way?' about, completed by the answer:
    ('add a white sedan ahead', '20 m') -> 'add a white sedan 20 m ahead'; ('add a red car', '30 m
    ahead, 5 to the right') -> 'add a red car 30 m ahead, 5 m to the right'; ('add a red car 25 m
    ahead on the left', '3 m') -> '... 25 m ahead and 3 m to the left'. None when the answer says
    neither a way nor a distance for the one way the command left open."""
    said = re.sub(
        r"^\s*(?:it\s+is\s+|it's\s+|about\s+|around\s+|roughly\s+)+",
        "",
        answer.strip().rstrip(".!"),
        flags=re.I,
    )
    if re.fullmatch(rf"{NUM}|{NUMBER_PHRASE}", said.strip(), re.I):  # "15", "fifteen": metres
        said = f"{said.strip()} m"
    said = metres_said(metric_distances(said))
    said_ways, said_numbered = _open_ways(said)
    lengths = DISTANCE_RE.findall(said)
    if (
        len(said_ways) == 1
        and not any(said_numbered)
        and len(lengths) == 1
        and said_ways[0].group("way").lower() not in SIDE_UNSAID
    ):  # "in front of us, 25 m"
        said = f"{lengths[0]} {_canonical_way(said_ways[0])}"
    text = metres_said(metric_distances(command.strip().rstrip(".!")))
    open_ways, numbered = _open_ways(text)
    and_more = " and " if any(numbered) else " "
    gps = gps_from(said)
    if gps is None and WAY_RE.search(said):
        ahead_m, left_m = offset_axes(said)
        given = {"ahead": ahead_m is not None or RADIAL_WORD_RE.search(said), "side": left_m is not None}
        if any(not given[AXIS_OF_WAY.get(found.group("way").lower(), "ahead")] for found in open_ways):
            return None  # "add a white sedan ahead" -> "3 m to the right": how far ahead is still unsaid
    if WAY_RE.search(said) or gps is not None:  # the answer says where: it replaces the open ways
        for found in reversed(open_ways):
            text = text[: found.start()] + text[found.end() :]
        where = f"at {said}" if gps is not None and not re.match(r"\s*at\b", said) else said
        kept = re.sub(r"(?:\s*(?:,|\band\b))+\s*$", "", text.rstrip())
        return f"{kept}{and_more}{where}"
    distance = re.fullmatch(rf"({NUM}\s*{LENGTH_UNIT})", said.strip(), re.I)
    if distance is None or len(open_ways) != 1 or open_ways[0].group("way").lower() in SIDE_UNSAID:
        return None
    found = open_ways[0]
    joiner = "and " if any(numbered) and not re.search(r"\band\s*$", text[: found.start()]) else ""
    placed = f"{joiner}{distance.group(1)} {_canonical_way(found)}"
    return f"{text[: found.start()]}{placed}{text[found.end() :]}"


def _open_ways(text: str) -> tuple[list[re.Match], list[bool]]:
    """The ways ``text`` says without their metres ('ahead' in 'add a car ahead'), and for every
    way it says whether its metres come with it."""
    ways = list(WAY_RE.finditer(text))
    numbered = [bool(re.search(rf"{NUM}\s*{LENGTH_UNIT}\s*$", text[: m.start()], re.I)) for m in ways]
    return [m for m, has in zip(ways, numbered, strict=True) if not has], numbered


LIST_WORDS_RE = re.compile(
    r"\b(?:there|here|around|now|in\s+(?:the\s+)?(?:scene|picture|panorama))\b|\bdo\s+we\s+have\b|\bwe\s+have\b"
)
"""What a question asking for every partner may say after its noun ('... are there in the scene?')."""
MODEL_ASKED_RE = re.compile(r"\bmodels?\b|\b3d\b|\bdrawn\s+as\b|^\s*uses?\b")
"""A question about the partners' 3D models ('which cars use the milk truck model?')."""
NOT_A_MODEL_NAME = frozenset(
    "the a an model models use uses used have has drawn as 3d with any its their own is are a".split()
)


def uses_model(partner: dict, asked: str) -> bool:
    """Whether the partner's chosen 3D model is the one the question names ('the milk truck model':
    every word in the model's id), or any model when it names none ('which cars have a model?')."""
    asset = partner.get("asset")
    words = [w for w in re.findall(r"[a-z0-9]+", asked.lower()) if w not in NOT_A_MODEL_NAME]
    return bool(asset) and all(w in re.split(r"[_\W]+", asset.lower()) for w in words)


def every_partner(text: str) -> bool:
    """Whether the text means every partner ('hide all', 'all cars', 'everything'), not all of one
    kind ('remove all vans', 'hide all lorries', 'delete all hatchbaks' with its typo)."""
    if not ALL_RE.search(text):
        return False
    after = re.search(r"\b(?:all|every|each)\s+(?:the\s+)?([a-z]+)", text, re.I)
    return not (after and kind_of_word(after.group(1).lower()) not in (None, "car"))


def kind_of_word(word: str) -> str | None:
    """The category a word names: 'trucks' -> 'truck', 'buses', 'lorries', 'hatchbak' (a typo);
    'car' for 'ones', 'cars' (any partner); None for a word that names no kind."""
    for plural, single in (("ies", "y"), ("es", ""), ("s", "")):
        if word.endswith(plural) and find_category(word[: -len(plural)] + single):
            word = word[: -len(plural)] + single
            break
    close = difflib.get_close_matches(word, CATEGORY_WORDS, n=1, cutoff=0.8) if len(word) >= 5 else []
    return find_category(word) or (find_category(close[0]) if close else None)


def _signed(metres: str | None, negative: bool) -> float | None:
    """A length the planner wrote, negative behind or to the right; None when it wrote none."""
    return None if metres is None else -float(metres) if negative else float(metres)


def _canonical_way(found: re.Match) -> str:
    way = found.group("way").lower()
    return CANONICAL_WAY.get(way, way)


ONE_AT_A_TIME = (
    "I add one partner at a time, each with its own place: 'add a white sedan 30 m ahead and a red suv 40 m "
    "ahead'. Nothing was changed."
)
PLACE_WORDS = r"\b(?:ahead|in front|behind|left|right|next to|beside|alongside)\b"
UNITLESS_LENGTH_RE = re.compile(
    rf"(?<![\w#.,])({NUM})"
    r"(?=\s+(?:(?:to|on)\s+(?:the|our|my)\s+)?(?:ahead|in front|behind|left|right|forwards?|back)\b)",
    re.I,
)


def metres_said(text: str) -> str:
    """'a white suv 15 ahead and 3 left' -> '... 15 m ahead and 3 m left': numbers before a way, when
    no partner's number ('car 9 ahead')."""
    out, last = [], 0
    for found in UNITLESS_LENGTH_RE.finditer(text):
        if re.search(r"\b(?:partner|car|vehicle|id|number)\s*$", text[: found.start()], re.I):
            continue
        out += [text[last : found.end()], " m"]
        last = found.end()
    return "".join(out) + text[last:]


def ego_place(ahead_m: float | None, left_m: float | None) -> str:
    """'30 m ahead and 5 m to the left' (to 0.1 m), as the Relative Pose instructions say it; an
    axis that is None is left out ('20 m ahead')."""
    parts = []
    if ahead_m is not None:
        ahead = round(ahead_m, 1)
        parts.append(f"{_fmt(abs(ahead))} m {'ahead' if ahead >= 0 else 'behind'}")
    if left_m is not None:
        left = round(left_m, 1)
        parts.append(f"{_fmt(abs(left))} m to the {'left' if left >= 0 else 'right'}")
    return " and ".join(parts)


def shorthand(text: str) -> str:
    """'hide 4', 'show 5 thru bldg', 'teh van' -> 'hide car 4', 'show car 5 through building', 'the van'."""
    # distances first ("a van twenty-five meters behind"), then partners' numbers ("car four")
    text = digits_for_words(metric_distances(THE_TYPO_RE.sub("the", text)))
    text = re.sub(r"\bthru\b", "through", text, flags=re.I)
    text = CLOSER_BY_RE.sub(r"\3 \1\2", text)  # "closer by 3 m": "3 m closer"
    text = re.sub(r"\bfwd\b", "forward", text, flags=re.I)
    text = re.sub(r"\bbldgs?\b", "building", text, flags=re.I)
    text = COUNT_RE.sub("the ", text)  # "the 2 trucks": the trucks (a count, no partner's number)
    # "hide 4", "5 see-through": the number of a partner (a command starting with one has no verb)
    named, count = BARE_NUMBER_RE.subn(lambda m: f"{m.group(1)} car {m.group(2)}".lstrip(), text)
    return NEXT_BARE_NUMBER_RE.sub(lambda m: f"{m.group(1)} car {m.group(2)}", named) if count else named


def colour_list(text: str) -> bool:
    """Whether ``text`` is a verbless 'car N colour' list ("car 1 yellow, car 3 black", "car 2 and car
    4 blue") that names colours only, the last partner's included."""
    lowered = text.lower()
    if not COLOUR_LIST_RE.fullmatch(lowered):
        return False
    phrases = [m.group(1) for m in PARTNER_COLOUR_RE.finditer(lowered)]
    return bool(phrases) and phrases[-1] is not None and all(colour_phrase(p) for p in phrases if p)


def colour_pairs_apart(clause: str) -> list[str]:
    """'hide car 5 and car 1 red' -> ['hide car 5', 'car 1 red']: a partner and its colour after
    'and' or a comma is a paint job of its own (a verbless one, planned as 'make car 1 red')."""
    cuts = list(PAIR_BOUNDARY_RE.finditer(clause))
    out, start = [], 0
    for index, cut in enumerate(cuts):
        end = cuts[index + 1].start() if index + 1 < len(cuts) else len(clause)
        piece = clause[cut.end() : end]
        pair = PARTNER_COLOUR_RE.fullmatch(re.sub(r"[,\s]+please\s*$|[.!]+$", "", piece.strip()))
        before = clause[start : cut.start()]
        shared = PAINT_VERB.search(before) and PARTNER_LAST_RE.search(before)  # "make car 7 and car 12 red"
        if pair and pair.group(1) and colour_phrase(pair.group(1)) and not shared:
            out += [clause[start : cut.start()], piece]
            start = end
    out.append(clause[start:])
    return [re.sub(r"^\s*(?:,\s*and|,|and)\s+", "", c) for c in out if c.strip(" ,")]


def joined_moves(clauses: list[str]) -> list[str]:
    """The clauses, with those that only go on a move ('move car 1 5 m forward and | car 2 3 m to the
    left') joined back to it: one move, with a partner and a way for each part."""
    out: list[str] = []
    for clause in clauses:
        if (
            out
            and re.search(MOVE_VERB, out[-1], re.I)
            and not re.match(rf"\s*{COMMAND_VERB}\b", clause, re.I)
        ):
            out[-1] = f"{out[-1]} and {clause}"
        else:
            out.append(clause)
    return out


def before_exception(text: str) -> str:
    """The text up to an exclusion ('... except car 3', '..., not blue'): what the command asks for."""
    found = EXCEPT_RE.search(text)
    return text if found is None else text[: found.start()]


def path_tokens(text: str) -> list[str]:
    return [m.group(1) for m in PATH_RE.finditer(text) if "/" in m.group(1) or m.group(1).endswith(".json")]


def _tool_call(name: str, args: dict, index: int = 0) -> dict:
    return {"name": name, "args": args, "id": f"rules-{name}-{index}", "type": "tool_call"}


def _called(message: object) -> str | None:
    """The tool a planner answer calls ('plan_tasks', 'ask_user', 'reply', ...), None for no call."""
    calls = getattr(message, "tool_calls", None)
    return calls[0]["name"] if calls else None


def _answer(name: str, args: dict) -> AIMessage:
    return AIMessage(content="", tool_calls=[_tool_call(name, args)])


def _reply(text: str, about: Sequence[str] = ()) -> AIMessage:
    """A plain answer; ``about``: the partners it is about, each once (one may be listed under two
    meanings, as behind a building and taken out of the picture)."""
    return _answer("reply", {"text": text, "about": list(dict.fromkeys(about))} if about else {"text": text})


def cars_words(ids: Sequence[str]) -> str:
    """'car 4', 'car 4 and car 7'."""
    return " and ".join(f"car {i}" for i in ids)


def _seen_words(partner: dict) -> str:
    """How much of a partner some camera shows: 'in view', or only its box ('centre_seen' False)."""
    return (
        "in view"
        if partner.get("centre_seen", True)
        else "partly in view (its box; its centre in no camera's view)"
    )


def _place_words(xy: Sequence[float]) -> str:
    """'20 m ahead and 11 m to the left' for a place in the ego frame (x ahead, y to the left)."""
    ahead, left = xy
    along = f"{abs(ahead):.0f} m {'ahead' if ahead >= 0 else 'behind'}"
    side = f"{abs(left):.0f} m to the {'left' if left >= 0 else 'right'}"
    return along if abs(left) < 0.5 else side if abs(ahead) < 0.5 else f"{along} and {side}"


# ---------------------------------------------------------------------------- the planner


class _Planner:
    """Reads one command against the context and produces the Task Management tool call."""

    def __init__(self, ctx: dict, forced_targets: Sequence[str] = ()):
        scene = ctx.get("scene") or {}
        self.ctx = ctx
        self.partners: list[dict] = scene.get("partners") or []
        self.ids = [str(p["id"]) for p in self.partners]
        self.focus: str | None = scene.get("focus")
        self.stitched: bool = bool(scene.get("stitched"))
        self.rig = (scene.get("rig") or {}).get("id")
        self.files: list[dict] = ctx.get("files") or []
        self.caps: dict = ctx.get("capabilities") or {}
        self.forced = list(forced_targets)  # the partners the user's answer to 'which partner?' named
        self.tasks: list[dict] = []
        self.new_ids: list[str] = []
        self.clause_ids: list[str] = []  # the partners the command's previous clause was about
        self.understood = True
        self.descriptions: dict[str, str] = {}

    # -- helpers
    def task(self, agent: str, instruction: str, partner_id: str | None = None) -> None:
        bare = instruction in (
            f"Box partner {partner_id}.",
            f"Re-measure partner {partner_id} on the panorama.",
        )
        if bare and any(t["agent"] == agent and t.get("partner_id") == partner_id for t in self.tasks):
            return  # "... at 39.95712, 116.31071, ...: mark it and box it": placed and boxed already
        item = {"agent": agent, "instruction": instruction}
        if partner_id is not None:
            item["partner_id"] = partner_id
        if item in self.tasks and agent != "relative_pose":
            return  # said twice, done once ("show the hidden car again"); a move or turn adds up
        self.tasks.append(item)

    def no_such(self, ids: Sequence[str], tail: str = ".") -> AIMessage:
        """'There is no car 9 in the scene (partners: 1, 2, 3).' (``tail`` ends it)."""
        return _reply(
            f"There is no car {', '.join(ids)} in the scene (partners: {', '.join(self.ids) or 'none'}){tail}"
        )

    def label(self, partner: dict) -> str:
        words = " ".join(w for w in (partner.get("color"), partner.get("category")) if w)
        return f"car {partner['id']} ({words})" if words else f"car {partner['id']}"

    def ask_which(self, candidates: list[dict] | None = None) -> AIMessage:
        candidates = candidates if candidates is not None else self.partners
        options = [self.label(p) for p in candidates]
        return _answer(
            "ask_user",
            {"question": f"{WHICH_PARTNER} " + ", ".join(options) + "?", "options": options},
        )

    def file_for(self, text: str, kind: str) -> str | None:
        """The registry id the command names: a typed path (resolved later, by the tool) or a name."""
        paths = path_tokens(text)
        if paths:
            return paths[0]  # the tool looks it up in the allow-list and refuses anything else
        lowered = text.lower()
        of_kind = [f for f in self.files if f.get("kind") == kind]
        for entry in of_kind:
            if re.search(rf"(?<![\w-]){re.escape(entry['id'].lower())}(?![\w-])", lowered):
                return entry["id"]
        for entry in of_kind:
            stem = entry["id"].removesuffix("-partners").lower()
            if stem and re.search(rf"\b{re.escape(stem)}\b", lowered):
                return entry["id"]
        if kind == "partners" and self.rig and any(f["id"] == f"{self.rig}-partners" for f in of_kind):
            if "sample" in lowered or re.search(r"\bthe partners\b|\bpartners file\b", lowered):
                return f"{self.rig}-partners"
        if "sample" in lowered and of_kind:
            return of_kind[0]["id"]
        return None

    def shown_through(self, ident: str) -> bool:
        """Whether partner ``ident`` (every partner, for "all") is already shown see-through."""
        chosen = [p for p in self.partners if ident in ("all", p["id"])]
        return bool(chosen) and all(p.get("see_through") for p in chosen)

    def resolve(self, text: str, *, allow_all: bool = True, describe: bool = True) -> list[str] | AIMessage:
        """Partner ids the command is about, or an ask_user message when it is ambiguous."""
        if self.forced:  # the answer to 'which partner?' is for the part that asked, not every part
            forced, self.forced = self.forced, []
            try:
                found = self.resolve(text, allow_all=allow_all, describe=describe)
            finally:
                self.forced = forced
            if _called(found) != "ask_user":
                return found  # "remove the truck and box the suv": the suv is no question
            mixed = self.listed(text)  # the rest of a list stays ("the van and the truck")
            return mixed if isinstance(mixed, list) and mixed else list(self.forced)
        excluded = EXCEPT_RE.search(text)
        if excluded:  # "every car except car 3", "make car 2 red, not car 3", "every truck but the black one"
            head, tail = text[: excluded.start()], text[excluded.start() :]
            every_kind = re.search(
                r"\b(?:every|each|all(?:\s+the)?)\s+(?!partners?\b|cars?\b|vehicles?\b)([a-z]+)", head
            )
            kinds = self.described("the " + every_kind.group(1)) if every_kind else None
            if kinds is not None:
                kept = [p["id"] for p in kinds]
            elif HIDDEN_RE.search(head):  # "every partner hidden behind buildings, except car 5"
                kept = self.hidden_ids()
            elif ALL_RE.search(head) or re.search(r"\b(?:every|all)\b", head, re.I):
                kept = [p["id"] for p in self.partners]
            else:
                kept = self.resolve(head, describe=describe)
            if isinstance(kept, AIMessage):
                return kept
            spared = self.by_place(tail.lower(), [p for p in self.partners if p["id"] in kept]) or []
            dropped = (
                set(explicit_ids(tail) or re.findall(rf"\b(\d+)\b{_NOT_A_UNIT}", tail))  # "all but 2"
                | {p["id"] for p in self.described(tail) or []}
                | {p["id"] for p in spared}  # "every car except the nearest one"
            )
            if kept == ["all"]:
                kept = [p["id"] for p in self.partners]
            absent = sorted(i for i in dropped if i.isdigit() and i not in self.ids)
            if absent:  # "hide all but 9": there is no car 9 to leave out
                return self.no_such(absent[:1], ". Nothing was changed.")
            left = [i for i in kept if i not in dropped]
            return (
                left
                if left or not kept
                else _reply("No partner is left after the exception. Nothing was changed.")
            )
        ids = explicit_ids(text)
        mixed = self.listed(text)  # "the van and car 3", "the green van and the black truck"
        if mixed:
            return mixed
        if ids:
            return ids
        if self.new_ids:
            return list(self.new_ids)
        if allow_all and every_partner(text):
            if HIDDEN_RE.search(text.lower()):  # "hide every car behind a building": those hidden
                return self.hidden_ids() or _reply(self.none_hidden())
            return ["all"]
        if not self.partners:
            return []
        known = {p["id"]: p for p in self.partners}
        lowered = text.lower()
        described = self.described(text) if describe else None
        placed = self.by_place(lowered, self.partners if described is None else described)
        if placed is not None:  # "the nearest truck", "the car in front of us"
            if not placed:
                return _reply("No partner is there. Nothing was changed.")
            if len(placed) == 1 or PLURAL_RE.search(lowered):
                return [p["id"] for p in placed]
            return self.ask_which(placed)
        if described is not None:
            if len(described) > 1 and ONE_OF_RE.search(lowered):
                return self.ask_which(described)
            if len(described) == 1 or (described and PLURAL_RE.search(lowered)):
                return [p["id"] for p in described]  # "the trucks", "both vans": every one described
            if len(described) > 1:
                return self.ask_which(described)
            listed = ", ".join(self.label(p) for p in self.partners)
            unfit = UNFIT_RE.search(lowered)  # "the motorbike": said as it was said
            what = f"'{unfit.group(0)}'" if unfit else "that description"
            return _reply(f"No partner fits {what} (partners: {listed}). Nothing was changed.")
        if HIDDEN_RE.search(lowered) and not re.search(
            r"\b(it|its|him|her|that one|this one|them)\b", lowered
        ):
            hidden_ids = self.hidden_ids()
            # "paint the hidden one": either kind; "show me the hidden car": the one behind a building
            if not re.search(
                r"\bbehind\b|\bbuildings?\b|\bthrough\b|\boccluded\b|\b(?:show|see|reveal)\b", lowered
            ):
                hidden_ids += [i for i in self.ids if self.user_hidden(i) and i not in hidden_ids]
            hidden = [p for p in self.partners if p["id"] in hidden_ids]  # "the hidden car": either kind
            if len(hidden) == 1:
                return [hidden[0]["id"]]
            if hidden:
                return self.ask_which(hidden)
        if ORDINAL_RE.search(lowered):  # "the first car": first in what order? ask
            return self.ask_which()
        unfit = UNFIT_RE.search(lowered)  # "the motorbike", "the big one": about no partner here
        if unfit:
            listed = ", ".join(self.label(p) for p in self.partners)
            return _reply(f"No partner fits '{unfit.group(0)}' (partners: {listed}). Nothing was changed.")
        if self.clause_ids:  # "show car 5 through the building and make it blue": the same partner
            return list(self.clause_ids)
        unread = UNREAD_PLURAL_RE.search(lowered)
        if unread:  # "remove the ones on fire", "the two-wheelers": not the last partners talked about
            listed = ", ".join(self.label(p) for p in self.partners)
            return _reply(f"No partner fits '{unread.group(0)}' (partners: {listed}). Nothing was changed.")
        last = [t.get("partner_id") for t in self.ctx.get("last_tasks") or []]
        named = list(known) if "all" in last else [i for i in dict.fromkeys(last) if i in known]
        # the partners a question just before was about ("where are the trucks?"), else the last change's
        asked = [i for i in self.ctx.get("asked_about") or [] if i in known]
        if len(asked) == 1:  # "is car 1 green?", then "make it red"
            return asked
        group = asked or named
        if re.search(r"\b(?:them|both|those|these|the two)\b(?!-)", lowered) and len(group) > 1:
            return group
        if re.search(r"\b(?:both|the two)\b", lowered) and len(self.partners) > 2:  # two of which?
            return self.ask_which()
        if len(group) > 1 and (asked or self.focus not in group or not PRONOUN_RE.search(lowered)):
            # "make it red" after a change to two: the last one ("it"); "hide" alone: which?
            return self.ask_which([known[i] for i in group])
        about = [i for i in dict.fromkeys(last) if i not in (None, "all")]
        if about and not named and not asked and PRONOUN_RE.search(lowered):  # "remove car 4", "make it blue"
            verb = "was" if len(about) == 1 else "were"
            undone = str(self.ctx.get("last_step") or "").startswith("undid")  # the undo of an add
            how = "taken away by the undo ('redo'" if undone else "removed in the last change ('undo'"
            return _reply(
                f"{cars_words(about).capitalize()} {verb} {how} brings it back); say which partner you "
                "mean. Nothing was changed."
            )
        if self.focus in known:
            return [self.focus]
        if len(self.partners) == 1:
            return [self.partners[0]["id"]]
        return self.ask_which()

    def colour_by_description(self, lowered: str) -> list[tuple[str, str]] | AIMessage:
        """'make the van blue and the truck red' -> [(van's id, 'blue'), (truck's id, 'red')]: each
        part names one partner by description, with its own colour or the next part's ('make the
        van and the hatchback red'); [] unless every part does, a question back when a part fits several."""
        parts = [p for p in re.split(r"\s*(?:,\s*and|,|\band\b)\s*", lowered) if p.strip()]
        if len(parts) < 2 or explicit_ids(lowered):
            return []
        named: list[tuple[str, str | None]] = []
        for part in parts:
            colour = last_colour(part)
            if colour and not re.search(rf"\b{re.escape(colour)}\W*$", part):
                colour = None  # "make the green van and ... blue": green describes the van
            kept = re.sub(rf"\b{re.escape(colour)}\W*$", "", part) if colour else part
            described = self.described(kept)
            if described == []:  # "make the van and the black truck yellow", with no black truck
                return self.no_fit(kept)
            if not described:
                return []
            if len(described) > 1 and not PLURAL_RE.search(part):
                answered = [p for p in described if p["id"] in self.forced]  # the answer to this question
                if not answered:
                    return self.ask_which(described)
                described = answered
            named += [(p["id"], colour) for p in described]
        out, following = [], None
        for ident, colour in reversed(named):
            following = colour or following
            if following is None:
                return []
            out.append((ident, following))
        return out[::-1]

    def listed(self, text: str) -> list[str] | AIMessage:
        """The partners of a list whose items are ids or descriptions ('the van and car 3'), in its
        order; [] unless it has two items or more and at least one is a description; a question
        back when an item fits several ('the van and the truck', with two trucks)."""
        parts = [p for p in re.split(r"\s*(?:,\s*and|,|\band\b|&)\s*", text) if p.strip()]
        if len(parts) < 2:
            return []
        named: list[str] = []
        described = 0
        for part in parts:
            ids = explicit_ids(part)
            found = None if ids else self.described(part)
            if ids:
                named += ids
            elif found and (len(found) == 1 or PLURAL_RE.search(part.lower())):
                named += [p["id"] for p in found]
                described += 1
            elif found and any(p["id"] in self.forced for p in found):
                named += [p["id"] for p in found if p["id"] in self.forced]
                described += 1
            elif found and (named or any(explicit_ids(rest) for rest in parts)):
                return self.ask_which(found)
            elif found == [] and (named or len(parts) > 1):  # "the van and the black truck", none black
                return self.no_fit(part)
            elif named:  # the rest of the command after the list ("... through the building")
                break
            else:
                return []
        return list(dict.fromkeys(named)) if described and len(named) > 1 else []

    def by_place(self, lowered: str, candidates: list[dict]) -> list[dict] | None:
        """The candidates where the text says ('in front of us', 'behind us', 'on the left', the
        nearest or farthest of them); None when it says nowhere."""
        picked = [p for p in candidates if p.get("ego_xy") is not None]
        said = False
        if FRONT_RE.search(lowered):
            picked, said = [p for p in picked if p["ego_xy"][0] > MARGIN_M], True
        if BEHIND_US_RE.search(lowered):
            picked, said = [p for p in picked if p["ego_xy"][0] < -MARGIN_M], True
        if said and re.search(r"\b(?:straight|directly|right|dead)\s+(?:ahead|behind|in front)\b", lowered):
            picked = [p for p in picked if abs(p["ego_xy"][1]) < LANE_HALF_WIDTH_M]  # in our lane
        side = SIDE_WORD_RE.search(lowered)
        if side:
            left = side.group(1) == "left"
            picked, said = (
                [p for p in picked if abs(p["ego_xy"][1]) > MARGIN_M and (p["ego_xy"][1] > 0) == left],
                True,
            )
        extreme = NEAREST_RE.search(lowered)
        if extreme and picked:
            rank = min if extreme.group(1) in ("nearest", "closest") else max
            picked, said = [rank(picked, key=lambda p: math.hypot(*p["ego_xy"]))], True
        return picked if said or extreme else None

    def hidden_ids(self) -> list[str]:
        """The partners the scene counts as hidden, in its order."""
        return [str(i) for i in (self.ctx.get("hidden") or {}).get("ids") or []]

    def none_hidden(self) -> str:
        definition = (self.ctx.get("hidden") or {}).get("definition", "no partners yet")
        return f"No partner counts as hidden here. Hidden means: {definition}."

    def described(self, text: str) -> list[dict] | None:
        """Partners matching 'the red one', 'the truck', 'both trucks' (None: the text describes none);
        the first phrase that describes a partner counts ('use the milk truck model for the van')."""
        lowered = text.lower()

        for match in DESCRIPTION_RE.finditer(lowered):
            word, noun = match.group(1), match.group(2)
            # "the farthest truck": where it is is by_place's to read, what kind it is is this
            if NEAREST_RE.fullmatch(word) and noun:
                word, noun = noun, None
            colour = find_colour(word)
            if (
                colour is not None
                and noun is None
                and colour == last_colour(lowered)
                and PAINT_VERB.search(lowered)
            ):
                continue  # "make them both yellow": the colour asked for, not a description
            category = kind_of_word(word)
            if colour is not None and noun:  # "the silver hatchback": a colour, then what it paints
                category = kind_of_word(noun)
            if colour is None and category in (None, "car"):
                continue
            return [
                p
                for p in self.partners
                if (colour is None or p.get("color") == colour)
                and (category in (None, "car") or p.get("category") == category)
            ]
        return None

    def inventory(self, hidden_only: bool) -> str:
        """A question about the partners, answered from the scene (nothing is changed)."""
        if not self.partners:
            return "There are no partners yet; tell me where one is, or load a partners file."
        hidden_ids = self.hidden_ids()
        chosen = [p for p in self.partners if not hidden_only or p["id"] in hidden_ids]
        if hidden_only and not chosen and not any(p.get("shown") is False for p in self.partners):
            return self.none_hidden()
        listed = "; ".join(
            f"car {p['id']} ({' '.join(w for w in (p.get('color'), p.get('category')) if w) or 'vehicle'}"
            + (", behind a building" if p["id"] in hidden_ids and not hidden_only else "")
            + (", shown through buildings" if p.get("see_through") and p.get("shown") is not False else "")
            + (", hidden from the picture" if p.get("shown") is False and not hidden_only else "")
            + ")"
            for p in chosen
        )
        what = "partner" if len(chosen) == 1 else "partners"
        text = f"{len(chosen)} {what}{' behind a building' if hidden_only else ''}: {listed}."
        taken_out = [p for p in self.partners if hidden_only and p.get("shown") is False]
        if taken_out:  # the other meaning of hidden: "hide car 1" took it out of the picture
            text += (
                " Taken out of the picture: "
                + "; ".join(
                    self.label(p) + (", also behind a building" if p["id"] in hidden_ids else "")
                    for p in taken_out
                )
                + "."
            )
        return text

    def about(
        self,
        ids: list[str],
        asked: str,
        colour: str | None = None,
        *,
        facing: tuple[dict, str] | None = None,
        heading: float | None = None,
    ) -> str:
        """'is car 5 hidden?', 'where is car 5?', 'what colour is car 2?', 'how far is the van?',
        'is car 5 see-through?', 'is the van in view?', 'is car 3 red?', 'is car 2 a truck?', 'is
        car 4 boxed?', 'what model does car 5 use?', 'which camera sees car 3?' (``asked``: state,
        where, distance, see_through, view, colour, kind, boxed, model or camera; ``colour``: the
        colour, or for kind the category, a yes/no question names): answered from the scene,
        nothing changed."""
        known = {p["id"]: p for p in self.partners}
        hidden = set(self.hidden_ids())
        lines = []
        for ident in ids:
            partner = known.get(ident)
            if partner is None:
                lines.append(f"there is no car {ident}")
                continue
            verdict, said = self.said(partner, asked, colour, ident in hidden)
            if asked == "heading":
                if facing or heading is not None:
                    verdict = self.facing_verdict(partner, facing, heading)
                _, yaw, towards = self.orientation_of(partner)
                if (
                    yaw is not None
                    and towards is not None
                    and degrees_apart(yaw, towards) <= FACING_TOLERANCE_DEG
                ):
                    said += ", towards us"
                elif (
                    yaw is not None
                    and towards is not None
                    and degrees_apart(yaw, towards + 180) <= FACING_TOLERANCE_DEG
                ):
                    said += ", away from us"
            lines.append(f"{verdict}{self.label(partner)} {said}")
        text = "; ".join(lines)
        return text[0].upper() + text[1:] + "."

    def orientation_of(self, partner: dict) -> tuple[float | None, float | None, float | None]:
        """(heading from north, yaw from our heading, the yaw that would face our car) of a partner,
        each None when the scene cannot tell."""
        ego_heading = ((self.ctx.get("scene") or {}).get("ego") or {}).get("heading_deg")
        heading, yaw, xy = partner.get("heading_deg"), partner.get("yaw_deg"), partner.get("ego_xy")
        if heading is None and ego_heading is not None and yaw is not None:
            heading = (ego_heading - yaw) % 360
        if yaw is None and heading is not None and ego_heading is not None:
            yaw = ego_heading - heading
        towards = bearing_deg(xy, (0.0, 0.0)) if xy and any(xy) else None
        return heading, yaw, towards

    def facing_verdict(self, partner: dict, facing: tuple[dict, str] | None, heading: float | None) -> str:
        """'yes: ' or 'no: ' to 'does it face north?' (within 22.5 degrees) or 'is it facing us?' (within
        30); '' when the scene cannot tell (no ego heading for a partner placed by its yaw)."""
        own_heading, own_yaw, towards = self.orientation_of(partner)
        if facing is not None:
            args = facing[0]
            if "facing" in args:  # towards our car, or away: from where it is
                if own_yaw is None or towards is None:
                    return ""
                return (
                    "yes: "
                    if degrees_apart(own_yaw, towards + (180 if args["facing"] == "away" else 0))
                    <= FACING_TOLERANCE_DEG
                    else "no: "
                )
            return (
                ""
                if own_yaw is None
                else "yes: "
                if degrees_apart(own_yaw, args["yaw_deg"]) <= 22.5
                else "no: "
            )
        if heading is None or own_heading is None:
            return ""
        return "yes: " if degrees_apart(own_heading, heading) <= 22.5 else "no: "

    @staticmethod
    def said(partner: dict, asked: str, named: str | None, behind: bool) -> tuple[str, str]:
        """(a 'yes: '/'no: ' or '', what follows the partner's label) for :meth:`about`; ``behind``:
        the scene counts it as hidden behind a building."""
        own = partner.get("color")
        if asked == "colour":
            verdict = "" if named is None else "yes: " if named == own else "no: "
            if own and (kept := partner.get("keeps_own_colours")):
                return verdict, f"is noted as {own}, but its {kept} model keeps its own colours"
            return verdict, f"is {own or 'of no set colour'}"
        if asked == "kind":  # "is car 2 a truck?"
            return ("yes: " if partner.get("category") == named else "no: "), (
                f"is a {partner.get('category') or 'vehicle'}"
            )
        if asked == "see_through":
            return "", f"{'is' if partner.get('see_through') else 'is not'} shown through the buildings"
        if asked == "size":  # "how big is car 3?": the size its box has, or would have
            size = " x ".join(f"{round(v, 1):g}" for v in partner.get("size_m") or [])
            boxed = "boxed" if partner.get("boxed") else "not boxed yet"
            return "", f"is {size} m (length x width x height; {boxed})" if size else "has no size known"
        if asked == "boxed":
            size = " x ".join(f"{round(v, 1):g}" for v in partner.get("size_m") or []) + " m"
            return "", f"is boxed ({size})" if partner.get("boxed") else "is not boxed"
        if asked == "model":
            model = partner.get("asset")
            return "", f"uses the {model} model" if model else "has no 3D model chosen yet"
        if asked == "heading":  # "which way is car 3 facing?"
            return "", facing_words(partner.get("heading_deg"), partner.get("yaw_deg"))
        if asked == "opacity":
            opacity = partner.get("opacity")
            opacity = 1.0 if opacity is None else opacity
            seen = "" if partner.get("see_through") else "; it shows when it is drawn through the buildings"
            return "", f"has opacity {opacity:.2f} ({(1 - opacity) * 100:.0f}% transparent){seen}"
        if asked == "camera":
            camera = partner.get("camera")
            if not camera:
                return "", "is in no camera's view"
            # in that camera's field of view; a building between may hide it there
            if behind:
                return "", f"is in camera {camera}'s view, behind a building"
            return "", f"is seen by camera {camera}"
        if asked == "view":
            seen = _seen_words(partner) if partner.get("visible") else "out of every camera's view"
            if partner.get("visible") and behind and not partner.get("see_through"):
                seen += ", but behind a building (drawn only when shown through it)"
            drawn = ", but taken out of the picture (not drawn)" if partner.get("shown") is False else ""
            return "", f"is {seen}{drawn}"
        state = "hidden behind a building" if behind else "not counted as hidden"
        if partner.get("see_through"):
            state += ", shown through the buildings"
        if partner.get("shown") is False:  # hidden the other way: the user took it out of the picture
            state = f"taken out of the picture (not drawn; {'also' if behind else 'not'} behind a building)"
        xy = partner.get("ego_xy")  # ego frame: x ahead, y to the left
        if asked in ("where", "distance") and xy is None:
            return "", "has no known place yet"
        if asked == "distance":
            return "", f"is {math.hypot(*xy):.0f} m away ({_place_words(xy)})"
        if asked == "where":
            seen = _seen_words(partner) if partner.get("visible") else "out of view"
            return "", f"is {_place_words(xy)}, {seen}, {state}"
        return "", f"is {state}"

    def asked(self, text: str) -> AIMessage | None:
        """The answer to a question about the partners ('where is car 3?', 'which cars are silver?'),
        or None when ``text`` is no question this can answer."""
        answer = self.question(text)
        lowered = CAN_SEE_RE.sub("are in view", text.lower())
        which = (
            WHICH_RE.match(lowered)
            or EXTREME_RE.match(lowered)
            or WHICH_WAY_RE.match(lowered)
            or HOW_MANY_RE.match(lowered)
            or HOW_MANY_KIND_RE.match(lowered)
            or WHICH_VERB_RE.match(lowered)
            or WHICH_KIND_RE.match(lowered)
        )
        if answer is None and which:
            such = which.groupdict().get("such")  # "how many red cars are behind us?": the red ones
            what = f"{such.strip()} {which.group('what')}" if such else which.group("what")
            answer = self.which(what)
            if answer is None and re.search(r"[a-z]", LIST_WORDS_RE.sub("", which.group("what"))):
                # "which cars are parked?": not a list of every partner, as if all of them were
                return _reply("I cannot answer that exactly. What I know: " + self.inventory(False))
            args = answer.tool_calls[0]["args"] if answer is not None and answer.tool_calls else {}
            if "about" in args and which.groupdict().get("how_many"):
                count = f"{len(args['about'])} of the {len(self.partners)} partners"
                listed = args["text"][:1].lower() + args["text"][1:]
                answer = _reply(f"{count}: {listed}", about=args["about"])
        return answer

    def ids_in(self, text: str) -> list[str]:
        """The partners ``text`` names by id, else by a description ([] when neither)."""
        return [i for i in explicit_ids(text) if i in self.ids] or [
            p["id"] for p in self.described(text) or []
        ]

    def one(self, text: str) -> dict | None:
        """The one partner ``text`` names by id or by a description only it fits, else None."""
        named = self.ids_in(text)
        found = [p for p in self.partners if p["id"] in named]
        return found[0] if len(found) == 1 and found[0].get("ego_xy") is not None else None

    def compared(self, word: str, rest: str) -> AIMessage | None:
        """'how far is car 2 from car 1?', 'is the van closer than the black truck?': two partners'
        places compared (None when ``rest`` compares no two partners)."""
        between = re.split(r"\b(?:from|than)\b", rest, maxsplit=1)
        if len(between) != 2:
            return None
        first, second = self.one(between[0]), self.one(between[1])
        unfit = [
            part
            for part in between
            if not explicit_ids(part) and (self.described(part) == [] or UNFIT_RE.search(part))
        ]
        if unfit and self.partners:  # "is the van closer than the black truck?" with no black truck
            words = re.sub(
                r"^\W*(?:is|are)\s+|\s+(?:closer|nearer|further|farther)(?:\s+away)?\s*$", "", unfit[0]
            )
            listed = ", ".join(self.label(p) for p in self.partners)
            return _reply(f"No partner fits '{words.strip(' ?.!')}' (partners: {listed}).")
        if first is None or second is None or first is second:
            return None
        a, b = (math.hypot(*p["ego_xy"]) for p in (first, second))
        if word.startswith("how"):
            apart = math.dist(first["ego_xy"], second["ego_xy"])
            text = f"{self.label(first)} and {self.label(second)} are {apart:.0f} m apart."
        elif closer := re.search(r"\b(?:closer|nearer|further|farther)\b", between[0]):
            yes = (a < b) == (closer.group(0) in ("closer", "nearer"))
            distances = f"{self.label(first)} is {a:.0f} m away, {self.label(second)} {b:.0f} m"
            text = f"{'Yes' if yes else 'No'}: {distances}."
        else:
            return None
        return _reply(text[0].upper() + text[1:], about=[first["id"], second["id"]])

    def no_fit(self, part: str) -> AIMessage:
        words = re.sub(rf"^\s*(?:{COMMAND_VERB}\s+)?", "", part.strip(), flags=re.I)
        listed = ", ".join(self.label(p) for p in self.partners)
        return _reply(f"No partner fits '{words}' (partners: {listed}). Nothing was changed.")

    def which(self, what: str) -> AIMessage | None:
        """'which cars are silver?', 'which car is closest?', 'which ones are in view?': the partners
        that fit (None when ``what`` says nothing this can filter by)."""
        what = re.sub(r"^\s*ahead\b", "in front", what)  # "which cars are ahead (of us)?"
        what = re.sub(r"\bto\s+(?:our|my|the)\s+(left|right)\b", r"on the \1", what)  # "to our left"
        colour = find_colour(what)
        category = next((k for w in re.findall(r"[a-z]+", what) if (k := kind_of_word(w))), None)
        kind_of = [  # "which trucks are behind us?", "how many red cars are behind us?": those only
            p
            for p in self.partners
            if (category in (None, "car") or p.get("category") == category)
            and (colour is None or p.get("color") == colour)
        ]
        picked = self.by_place(what, kind_of)
        if picked is None:
            hidden = set(self.hidden_ids())
            facing, heading = facing_from(what), heading_from(what)
            tests = [
                (colour, lambda p: p.get("color") == colour),
                (  # "which cars use the milk truck model?" is about the model, not the kind
                    category not in (None, "car") and not MODEL_ASKED_RE.search(what),
                    lambda p: p.get("category") == category,
                ),
                (
                    re.search(r"\bin view\b|\bvisible\b|\bseen\b", what),
                    lambda p: bool(p.get("visible")) and p.get("shown") is not False,
                ),
                (  # "how many partners are in the picture?": not those taken out of it
                    re.search(r"\bin\s+(?:the\s+)?(?:picture|panorama|image)\b|\bdrawn\b", what),
                    lambda p: p.get("shown") is not False,
                ),
                (
                    re.search(r"\bsee[- ]?through\b|\bthrough\b|\bx-?ray", what),
                    lambda p: bool(p.get("see_through")),
                ),
                (re.search(r"\bboxed\b", what), lambda p: bool(p.get("boxed"))),
                (
                    re.search(r"\b(?:transparent|translucent|faded)\b", what),
                    lambda p: (p.get("opacity") or 1.0) < 1.0,
                ),
                (
                    MODEL_ASKED_RE.search(what),
                    (lambda p: not p.get("asset"))
                    if re.search(r"\b(?:no|without)\b", what)
                    else (lambda p: uses_model(p, what)),
                ),
                (HIDDEN_RE.search(what), lambda p: p["id"] in hidden),
                (facing or heading is not None, lambda p: self.facing_verdict(p, facing, heading) == "yes: "),
            ]
            chosen = [test for asked, test in tests if asked]
            if not chosen:
                return None
            if len(chosen) == 1 and HIDDEN_RE.search(what):  # "which partners are hidden?": as listed
                taken_out = [p["id"] for p in self.partners if p.get("shown") is False]
                return _reply(self.inventory(True), about=[*self.hidden_ids(), *taken_out])
            picked = [p for p in self.partners if all(test(p) for test in chosen)]
        if not picked:
            return _reply(f"None of the {len(self.partners)} partners fits '{what.strip(' ?.!')}'.")
        listed = "; ".join(self.label(p) for p in picked)
        return _reply(listed[0].upper() + listed[1:] + ".", about=[p["id"] for p in picked])

    def question(self, text: str) -> AIMessage | None:
        """The answer to a question about named partners ('where is the black truck?'), a question
        back when it could mean several, or None when ``text`` is no such question."""
        lowered = text.lower()
        same = SAME_COLOUR_ASKED_RE.match(lowered)
        if same:  # "is car 4 the same colour as car 1?", "does car 4 match car 1?"
            pair = [self.ids_in(same.group(k)) for k in ("a", "b")]
            if all(len(ids) == 1 for ids in pair) and pair[0] != pair[1]:
                first, second = (next(p for p in self.partners if p["id"] == ids[0]) for ids in pair)
                a, b = first.get("color") or "of no set colour", second.get("color") or "of no set colour"
                verdict = (
                    f"Yes: both are {a}"
                    if a == b
                    else f"No: {self.label(first)} is {a}, {self.label(second)} {b}"
                )
                return _reply(verdict + ".", about=[first["id"], second["id"]])
        other = AT_ANOTHER_RE.search(lowered) or AS_ANOTHER_RE.search(lowered)
        if other and FACING_ASKED_RE.match(lowered):  # "is car 3 facing the same way as the van?"
            return self.faces_another(lowered, other)
        if FACING_ASKED_RE.match(lowered) and ANY_PARTNER_RE.search(lowered) and orientation_words(lowered):
            return None  # "are any of the cars facing us?": asked of every partner, in aim()
        asked = QUESTION_RE.match(lowered)
        if asked is None:
            return None
        rest = lowered[asked.end() :]  # "what's the colour of | the van": the partner is after the asking
        compared = self.compared(asked.group("word"), rest)
        if compared is not None:
            return compared
        ids = explicit_ids(text)
        if not ids and EVERY_PARTNER_RE.search(rest):  # "where is each car?", "where are the partners?"
            ids = list(self.ids)
        if not ids:
            described = self.described(rest)
            if described and len(described) > 1 and not ONE_OF_RE.search(rest):  # "where is the truck?"
                ids = [p["id"] for p in described]  # a question changes nothing: all that fit are answered
        if not ids:
            if described is None and self.by_place(rest, self.partners) is None:
                if not PRONOUN_RE.search(rest) and not HIDDEN_RE.search(rest):
                    return None  # "is there anything new?": not about a partner
            found = self.resolve(rest, allow_all=False)
            if isinstance(found, AIMessage):
                return found
            ids = found
        if not ids:
            return None
        if not set(ids) & set(self.ids):  # "what size is car 14?"
            return self.no_such(ids)
        word = asked.group("word")
        kinds = {
            "how is": "heading",
            "how are": "heading",
            "what direction": "heading",
            "which direction": "heading",
            "how transparent": "opacity",
            "how opaque": "opacity",
            "how see-through": "opacity",
            "what's the opacity": "opacity",
            "whats the opacity": "opacity",
            "what is the opacity": "opacity",
            "what's the transparency": "opacity",
            "what is the transparency": "opacity",
            "what opacity": "opacity",
            "how big": "size",
            "how large": "size",
            "how long": "size",
            "how wide": "size",
            "how tall": "size",
            "how high": "size",
            "what's the size": "size",
            "whats the size": "size",
            "what is the size": "size",
            "what size": "size",
            "how": "distance",
            "where": "where",
            "what model": "model",
            "which model": "model",
            "which camera": "camera",
            "what camera": "camera",
            "in which camera": "camera",
            "in what camera": "camera",
            "which way": "heading",
            "what heading": "heading",
            "what's the heading": "heading",
            "whats the heading": "heading",
            "what is the heading": "heading",
            "what": "colour",
        }
        kind = next((k for start, k in kinds.items() if word.replace(" 3d", "").startswith(start)), "state")
        if kind == "where" and re.search(r"\b(?:heading|going|facing|pointing)\W*$", rest):
            kind = "heading"  # "where is car 4 heading?"
        colour = None
        if kind == "state":  # a yes/no question: about what?
            kind = next((k for k, topic in YES_NO_TOPICS if topic.search(lowered)), "state")
            either = re.search(r"\bor\b", rest)  # "is the suv red or silver?": no yes or no
            colour = last_colour(rest) if kind == "state" and not either else None
            kind = "colour" if colour or (either and last_colour(rest)) else kind
            kind_asked = KIND_ASKED_RE.search(rest)  # "is car 2 a truck?"
            if kind == "state" and kind_asked and find_category(kind_asked.group(1)):
                kind, colour = "kind", find_category(kind_asked.group(1))
        aim = {"facing": facing_from(rest), "heading": heading_from(rest)} if kind == "heading" else {}
        if aim and word in ("is", "are") and aim["heading"] is None:  # "is car 2 heading 90?"
            number = re.search(rf"\b(?:heading|facing|pointing)\s+({NUM})\b", rest)
            aim["heading"] = _num(number.group(1)) % 360 if number else None
        return _reply(self.about(ids, kind, colour, **aim), about=[i for i in ids if i in self.ids])

    # -- the intents
    def repeated(self, lowered: str) -> AIMessage:
        """'again', 'once more', 'even more': the last change's steps again, when they add up (a move,
        a turn, an opacity step); a change to a value done again changes nothing, and says so. 'A bit
        more' after '50% transparent' is a step more transparent."""
        last = self.ctx.get("last_tasks") or []
        if not last:
            return _reply("There is no change to do again yet. Nothing was changed.")
        if self.ctx.get("last_change_correctable") is False:
            return _reply("The last step was an undo or redo; say what to do again. Nothing was changed.")
        steps = [t for t in last if STEP_INSTRUCTION_RE.match(t["instruction"])]
        set_opacity = [t for t in last if t["instruction"].startswith("Set the opacity of partner ")]
        if (
            not steps
            and set_opacity
            and re.search(r"\b(?:even|a bit|a little|some)\s+more\b|^\W*more\b", lowered)
        ):
            step = (
                0.1
                if re.search(r"\b(?:a bit|a little|slightly|a touch|tiny bit|little bit)\b", lowered)
                else 0.2
            )
            went = re.search(
                r"opacity (\d+(?:\.\d+)?) -> (\d+(?:\.\d+)?)", str(self.ctx.get("last_change") or "")
            )
            way = (
                "more opaque" if went and float(went.group(2)) > float(went.group(1)) else "more transparent"
            )
            steps = [
                {**t, "instruction": f"Make partner {t['partner_id']} {way} by {_fmt(step)}."}
                for t in set_opacity
            ]
        if not steps:
            return _reply(
                "Doing the last change again would change nothing: it set things to a value. 'Again' "
                "repeats a move, a turn or a transparency step. Nothing was changed."
            )
        return _answer("plan_tasks", {"tasks": steps})

    def last_change_words(self) -> str:
        """The answer to 'what did you just do?': the newest change, from the session's history."""
        if step := self.ctx.get("last_step"):  # an undo or redo
            return f"The last step: I {step}."
        said = self.ctx.get("last_change")
        if not said:
            return "Nothing has been changed yet in this session."
        if self.ctx.get("last_change_correctable") is False:
            return f"The last step was an undo or redo; the scene is now as this change left it: {said}."
        return f"The last change: {said}."

    def last_change_was_to_several(self) -> bool:
        """Whether the newest change (still the scene's last) was to two partners or more."""
        touched = {t.get("partner_id") for t in self.ctx.get("last_tasks") or []} - {None}
        return bool(self.ctx.get("last_change_correctable")) and (len(touched) > 1 or "all" in touched)

    def in_state(self, text: str) -> str | AIMessage:
        """'hide the see-through ones' -> 'hide car 5': the partners a state describes, by number (the
        words 'see-through' would otherwise ask to show them so)."""
        match = STATE_DESCRIBED_RE.search(text)
        if match is None:
            return text
        if match.group("faded"):
            chosen = [p["id"] for p in self.partners if (p.get("opacity") or 1.0) < 1.0]
            state = "transparent"
        else:
            chosen = [p["id"] for p in self.partners if p.get("see_through")]
            state = "shown through the buildings"
        if not chosen:
            return _reply(f"No partner is {state} now. Nothing was changed.")
        return text[: match.start()] + cars_words(chosen) + text[match.end() :]

    def borrowed_colour(self, text: str) -> str | AIMessage:
        """'make car 3 the same colour as car 4' -> 'make car 3 black' (car 4 is black); the text
        as it is when it borrows no colour; a reply when the partner it names has none."""
        # "match car 2 to car 1": car 2 takes car 1's colour
        text = MATCH_TO_RE.sub(lambda m: f"make {m.group('who')} the same colour as ", text)
        if QUESTION_RE.match(text.lower()) or re.match(r"\s*(?:does|do|did)\b", text, re.I):
            return text  # "what's the colour of the van?", "does car 4 match car 1?" ask
        searched = 0
        while match := SAME_COLOUR_RE.search(text, searched):  # each borrowing, front to back
            reference = match.group("ref")
            named = self.ids_in(reference)
            found = [p for p in self.partners if p["id"] in named]
            if len(found) != 1:
                which = (
                    "could be " + " or ".join(self.label(p) for p in found) if found else "fits no partner"
                )
                return _reply(f"'{reference.strip()}' {which}; say whose colour to use. Nothing was changed.")
            # "make car 2 red and car 3 match car 2": the colour this command gives car 2 first
            colour = colour_per_partner(text[: match.start()]).get(found[0]["id"]) or found[0].get("color")
            if not colour:
                return _reply(f"{self.label(found[0])} has no colour set to copy. Nothing was changed.")
            text = text[: match.start()] + " " + colour + text[match.end() :]
            searched = match.start() + 1 + len(colour)
        return text

    def plan(self, text: str) -> AIMessage:
        """The planner's answer to a command: a plan, a question back, undo/redo or a reply."""
        text = plain_text(text)
        answer = self.read(text)
        if _called(answer) == "ask_user" and answer.tool_calls[0]["args"]["question"] == MOVE_QUESTION:
            unknown = [i for i in explicit_ids(text) if i not in self.ids]
            if unknown:  # "move car 9": how far is no question for a car not there
                return self.no_such(unknown, ". Nothing was changed.")
            if not self.partners:
                return _reply("There are no partners yet to move. Nothing was changed.")
        return self.within_reach(self.of_known_partners(answer))

    @staticmethod
    def within_reach(answer: AIMessage) -> AIMessage:
        """A plan that places or moves a partner farther than the tools take ('add a blue car 1,200
        m ahead') is refused in words, not by the tool's argument check."""
        if _called(answer) != "plan_tasks":
            return answer
        lengths = [
            float(found.group(1))
            for task in answer.tool_calls[0]["args"]["tasks"]
            if task["agent"] == "relative_pose"
            for found in TASK_LENGTH_RE.finditer(task["instruction"])
        ]
        if lengths and max(lengths) > MAX_OFFSET_M:
            return _reply(
                f"{_fmt(max(lengths))} m is too far: I place and move partners at most {MAX_OFFSET_M:g} m "
                "from our car (or from where they are). Nothing was changed."
            )
        return answer

    def of_known_partners(self, answer: AIMessage) -> AIMessage:
        """A plan whose tasks name a partner that is not in the scene, and that no task of the plan
        places or loads, is refused before any tool runs ('remove car 9', 'make car 9 red')."""
        if _called(answer) != "plan_tasks" or answer.tool_calls[0]["args"].get("revert_last"):
            return answer
        tasks = answer.tool_calls[0]["args"]["tasks"]
        if any(t["instruction"].startswith("Load partners") for t in tasks):
            return answer  # the file says which partners come
        placed = {t.get("partner_id") for t in tasks if t["instruction"].startswith("Place partner")}
        missing = [
            i
            for i in dict.fromkeys(t.get("partner_id") for t in tasks)
            if i not in (None, "all") and i not in self.ids and i not in placed
        ]
        return self.no_such(missing, ". Nothing was changed.") if missing else answer

    def read(self, text: str) -> AIMessage:
        stripped = POSSIBLE_RE.sub("", shorthand(text.strip()))  # "is it possible to ..."
        second = SECOND_THOUGHT_RE.search(stripped)
        if second and second.start() > 0:  # "hide car 1, actually no, hide car 3": the second thought
            stripped = stripped[second.end() :]
        if CANCELLED_AT_END_RE.search(stripped):  # "hide car 5, wait, no": nothing
            return _reply("OK, nothing was changed.")
        if other := OTHER_PARTNER_RE.match(stripped):  # "make car 2 green, sorry, car 4"
            head = re.sub(
                rf"\b{VEHICLE}\s*(?:#\s*)?\d+(?:\s*(?:,|and)\s*#?\d+\b)*",
                other.group("target"),
                other.group("head"),
                flags=re.I,
            )
            stripped = f"{head} {other.group('rest') or ''}".strip()
        for pattern, wording in ASKED_AS:  # "what is car 9's position?" -> "where is car 9?"
            if found := pattern.match(stripped):
                stripped = wording.format(found.group("who") or found.groupdict().get("of"))
        if LAST_CHANGE_ASKED_RE.fullmatch(stripped):
            return _reply(self.last_change_words())
        stripped = self.borrowed_colour(metric_distances(stripped))
        if isinstance(stripped, AIMessage):
            return stripped
        stripped = self.in_state(stripped)
        if isinstance(stripped, AIMessage):
            return stripped
        lowered = stripped.lower()
        if not stripped:
            return _reply("Please type a command. " + HELP)
        history = HISTORY_RE.fullmatch(lowered)
        if history:
            count = re.search(r"\b(\d+)\b", lowered)
            if count:
                steps = min(int(count.group(1)), 50)
            elif re.search(r"\b(?:everything|all)\b", lowered):
                steps = 50  # the most one call takes; the history stops at the first scene
            elif re.search(r"\bboth\b", lowered) and self.last_change_was_to_several():
                steps = 1  # "make car 1 and car 2 red", "undo both": that one change
            else:
                times = {"twice": 2, "two": 2, "both": 2, "three": 3, "thrice": 3, "four": 4, "five": 5}
                steps = next((n for word, n in times.items() if re.search(rf"\b{word}\b", lowered)), 1)
            return _answer("redo" if history.group("verb") == "redo" else "undo", {"steps": steps})
        mixed = re.search(r"(?:\bthen|\band|,)\s+(?:undo|redo)\b", lowered)  # "make car 4 blue, then undo"
        if (re.match(r"^\s*(?:undo|redo|revert)\b", lowered) or mixed) and not re.search(
            r"\bstitch", lowered
        ):
            return _reply(
                "I can undo or redo whole changes, newest first ('undo', 'undo 2', 'redo'), and nothing "
                "else in the same command. Nothing was changed."
            )
        if re.match(r"^\s*(?:(?:hi|hello|hey)[,!.]*\s+)?(help|\?|what can you do)", lowered):
            return _reply(HELP)
        if re.match(r"^\s*(hi|hello|hey|thanks|thank you)\b", lowered) and len(lowered.split()) <= 3:
            return _reply("Hello! " + HELP)
        if re.match(r"^\s*(?:are|is)\s+(?:there\s+)?any\b", lowered) and re.search(HIDDEN_WORD, lowered):
            return _reply(self.inventory(True))
        both = QUESTION_THEN_COMMAND_RE.match(stripped)
        if both:  # the command, with "it" meaning what the question was about
            asked = self.asked(both.group("question"))
            about = asked.tool_calls[0]["args"].get("about", []) if asked is not None else []
            self.clause_ids = [i for i in about if i in self.ids] or self.clause_ids
            planned = self.plan(both.group("command"))
            if _called(asked) == "reply" and _called(planned) == "plan_tasks":
                args = planned.tool_calls[0]["args"]
                planned = _answer("plan_tasks", {**args, "answer": asked.tool_calls[0]["args"]["text"]})
            return planned
        answer = self.asked(stripped)
        if answer is not None:
            return answer
        if UNBOX_RE.search(lowered):
            return _reply(
                "A partner's box cannot be taken off on its own; 'hide car 3' takes the partner, box and "
                "all, out of the picture. Nothing was changed."
            )
        specific = SPECIFIC_QUESTION_RE.search(lowered)  # "which cars are within 10 m?": no list asked
        if not specific and re.match(
            r"^\s*(?:what|which|list|how many|show me the list of)\b.*\b(?:partners?|cars?|vehicles?)\b",
            lowered,
        ):
            hidden_only = bool(re.search(HIDDEN_WORD, lowered))
            return _reply(
                self.inventory(hidden_only), about=self.hidden_ids() if hidden_only else list(self.ids)
            )
        if re.match(r"^\s*(?:what|which|who|why)\b", lowered):  # a question changes nothing
            unknown = [i for i in explicit_ids(lowered) if i not in self.ids]
            if unknown:
                return self.no_such(unknown)
            return _reply(
                "I cannot answer that exactly. What I know: "
                + self.inventory(bool(HIDDEN_RE.search(lowered)))
            )
        if re.search(r"\b(video|movie|clip|animation)\b", lowered):
            if VIDEO_LIMIT_RE.search(lowered):  # "a video with only car 1", "... but leave out car 2"
                return _reply(
                    "The video draws every partner that is in the picture: take the others out first "
                    "('only show car 1', 'hide car 2'), then ask for the video. Nothing was changed."
                )
            if self.caps.get("video"):
                fps = re.search(rf"({NUM})\s*(?:fps|frames per second)", lowered)
                instruction = "Make a video of the sequence" + (f" at {fps.group(1)} fps." if fps else ".")
                return _answer(
                    "plan_tasks", {"tasks": [{"agent": "foreground_rendering", "instruction": instruction}]}
                )
            return _reply(
                "Video is not available yet in this build (there is no video writer); I can show the "
                "current frame with its partners marked and boxed."
            )
        redone = self.instead(stripped)  # "no, make car 3 blue instead": the whole command, in its place
        if redone is not None:
            return redone
        recoloured = self.bare_colour(lowered)
        if recoloured is not None:
            return recoloured
        replaced = self.bare_distance(lowered)  # "no, 30 m" after "add a white sedan 20 m ahead"
        if replaced is not None:
            return replaced
        if colour_list(lowered):  # "car 1 yellow, car 3 black"
            return self.command("make " + stripped, "make " + lowered)
        left_out = LEFT_OUT_RE.fullmatch(lowered)
        if left_out and (answer := self.left_out_of_last_change(left_out.group("who"))) is not None:
            return answer  # "make the trucks red", "not car 4": car 4 as it was
        correction = re.match(
            r"^\s*(no|nope|not that|wrong|not this|i meant|not (?:car|partner)\s*#?\d+)\b", lowered
        )
        if correction and (
            re.search(r"\b(other|another|different|meant)\b", lowered)
            or explicit_ids(lowered)
            or self.described(lowered)
        ):
            return self.correct(lowered)
        if CORRECTION_RE.fullmatch(lowered) and CORRECTING_WORD.search(lowered):
            return self.correct(lowered)
        if REPEAT_RE.fullmatch(lowered):  # "again", "even more": the last step once more
            return self.repeated(lowered)
        if ALSO_RE.fullmatch(lowered) and ALSO_WORD.search(lowered):
            return self.correct(lowered, keep_last=True)
        if TAKE_BACK_RE.fullmatch(lowered):  # "hide car 5", "actually, don't": the change just made
            if self.ctx.get("last_change_correctable"):
                return _answer("undo", {"steps": 1})
            return _reply("OK, nothing was changed.")
        if CANCELLED_RE.search(lowered):
            return _reply("OK, nothing was changed.")
        # a semicolon always ends a command: "hide 2; frobnicate 4; remove 5" has three
        parts = [c for part in re.split(r"\s*;\s*", stripped) for c in CLAUSE_RE.split(part) if c]
        clauses = joined_moves([p for c in parts for p in colour_pairs_apart(c) if p.strip()])
        # "4 m closer", "and 2 m to the left": a move with no verb and no partner moves "it"
        clauses = [f"move it {c}" if VERBLESS_MOVE_RE.fullmatch(c) else c for c in clauses]
        if len(clauses) == 1 and NEGATED_RE.match(lowered):
            return self.nothing_for(stripped) or _reply("OK, nothing was changed.")
        if len(clauses) == 1 and VERBLESS_MOVE_RE.fullmatch(stripped):
            stripped, lowered = f"move it {stripped}", f"move it {lowered}"
        if len(clauses) == 1 and ADDED_NOWHERE_RE.fullmatch(lowered):  # "add a white sedan": where?
            return ask_place(
                "Where is it? Say how far and which way from us, in metres: '20 m ahead' or '30 m ahead and "
                "5 m to the left' (or its GPS position)."
            )
        if len(clauses) == 1:
            return self.command(stripped, lowered)
        pending = ""
        for index, clause in enumerate(clauses):  # each clause read on its own, the tasks in one plan
            if index and QUESTION_START_RE.match(clause):  # "paint 4 green; where is car 4?"
                return _reply(f"Ask {clause.strip()!r} on its own, after the command. Nothing was changed.")
            if index and re.match(ANOTHER_ONE, clause, re.I):
                clause = "add " + clause  # the verb of the command's first new partner
            if colour_list(clause):
                clause = "make " + clause  # "hide car 5 and car 1 red": car 1 is painted
            elif index and TURN_VERB_RE.match(clauses[index - 1]) and not STARTS_WITH_VERB.match(clause):
                clause = "turn " + clause  # "turn car 2 90 degrees left and car 4 90 degrees right"
            clause = pending + clause
            keeps_drawn = KEEP_DRAWN_RE.match(clause) and not any(
                self.user_hidden(i) for i in explicit_ids(clause)
            )
            if (
                NO_BOX_CLAUSE_RE.match(clause.lower()) and self.new_ids
            ):  # "mark car 14 at ... but don't box it"
                self.tasks = [
                    t
                    for t in self.tasks
                    if not (t["agent"] == "perspective" and t.get("partner_id") in self.new_ids)
                ]
                continue
            if (
                NEGATED_RE.match(clause) or keeps_drawn
            ):  # "don't remove car 3, make it red": nothing for car 3
                refused = self.nothing_for(clause)
                if refused is not None:
                    return refused
                continue
            before = len(self.tasks)
            answer = self.command(clause, clause.lower())
            added = self.tasks[before:]
            following = clauses[index + 1] if index + 1 < len(clauses) else None
            if not self.understood and following and not self.own_command(following):
                pending = clause + " and "  # "make car 2 and car 3 more transparent": one predicate
                continue
            pending = ""
            if _called(answer) != "plan_tasks":
                return answer  # a question back, or a reply saying why not
            if not added and not self.understood:  # (understood, nothing new: "...: mark it and box it")
                return _reply(
                    f"I did not understand {clause[:80]!r} in that command; nothing was changed. {HELP}"
                )
            ids = [t["partner_id"] for t in added if t.get("partner_id") not in (None, "all")]
            self.clause_ids = list(dict.fromkeys(ids)) or self.clause_ids
        return _answer("plan_tasks", {"tasks": self.tasks})

    def bare_colour(self, lowered: str) -> AIMessage | None:
        """'no, blue', 'I meant yellow': a colour alone repaints what 'it' is; right after a change
        that only painted, with a correcting word, in place of that change (undo then goes back past
        both). 'not red, blue' is about what is red: the last paint job if that was red, else the red
        partner."""
        match = BARE_COLOUR_RE.fullmatch(lowered)
        colour = colour_phrase(match.group("colour")) if match else None
        if colour is None:
            return None
        lead, tail = match.group("lead"), match.group("tail")
        not_said = re.search(r"\bnot\s+([a-z]+(?:\s+[a-z]+)?)", lead)
        not_colour = colour_phrase(not_said.group(1).strip()) if not_said else None
        if not_said and not_colour is None:
            return None  # "not car 2, blue" is not about a colour: left to the other readings
        last = self.ctx.get("last_tasks") or []
        painted_only = bool(last) and all(t.get("agent") == "asset_management" for t in last)
        painted = [t for t in last if re.search(r"^Paint partner \S+ (.+)\.$", t.get("instruction", ""))]
        if not_colour is not None and not any(t["instruction"].endswith(f" {not_colour}.") for t in painted):
            return self.command(f"make the {not_colour} one {colour}", f"make the {not_colour} one {colour}")
        correcting = re.search(
            r"\b(?:no|nope|actually|rather|instead|meant|mean|not|make that|sorry|oops|change that)\b",
            lead + tail,
        )
        if correcting and painted_only and self.ctx.get("last_change_correctable"):
            return self.instead(f"no, make it {colour} instead")
        return self.command(f"make it {colour}", f"make it {colour}")

    def bare_distance(self, lowered: str) -> AIMessage | None:
        """'no, 30 m', 'actually 25 m ahead', 'sorry, 3 m to the left': right after a partner was placed
        or moved by metres, that change again with this distance in place of the one said (the axis
        named, else the one the change used); None when the text is no such correction."""
        match = BARE_DISTANCE_RE.fullmatch(lowered)
        if match is None:
            return None
        last = list(self.ctx.get("last_tasks") or [])
        found = [(i, OFFSET_TASK_RE.search(t.get("instruction", ""))) for i, t in enumerate(last)]
        found = [(i, m) for i, m in found if m is not None]
        if len(found) != 1 or not self.ctx.get("last_change_correctable"):
            return _reply(
                "I can change a distance right after placing or moving a partner by metres ('add a white "
                "sedan 20 m ahead', then 'no, 30 m'). Nothing was changed."
            )
        index, offset = found[0]
        length, way = float(match.group("length")), (match.group("way") or "").lower()
        if offset.group("radial") and way:
            return _reply(
                f"The last move was {offset.group('radial')}; say the new one whole ('move it "
                f"{_fmt(length)} m {way}'). Nothing was changed."
            )
        if offset.group("radial"):
            new = f"{_fmt(length)} m {offset.group('radial')}"
        else:
            ahead = _signed(offset.group("ahead"), offset.group("back") == "behind")
            left = _signed(
                offset.group("left") or offset.group("left_only"),
                (offset.group("side") or offset.group("side_only")) == "right",
            )
            if way in ("left", "right", "to the left", "to the right"):
                left = length if way.endswith("left") else -length
            elif way:
                ahead = -length if way in ("behind", "back") else length
            elif ahead and left:  # the words of the place being corrected, with the user's metres
                along, side = (
                    "ahead" if ahead > 0 else "behind",
                    "to the left" if left > 0 else "to the right",
                )
                return _reply(
                    f"Which distance: {along} or to the side? Say 'no, {_fmt(length)} m {along}' or "
                    f"'no, {_fmt(length)} m {side}'. Nothing was changed."
                )
            elif left:
                left = math.copysign(length, left)
            else:
                ahead = math.copysign(length, ahead or 1.0)
            new = ego_place(ahead, left)
        task = last[index]
        instruction = task["instruction"][: offset.start()] + new + task["instruction"][offset.end() :]
        last[index] = {**task, "instruction": instruction}
        return _answer("plan_tasks", {"tasks": last, "revert_last": True})

    def own_command(self, clause: str) -> bool:
        """Whether a clause is a command of its own (a verb, or partners with their colours), not the
        rest of the one before ("make car 2 and | car 3 more transparent")."""
        return bool(STARTS_WITH_VERB.match(clause)) or colour_list(clause)

    def instead(self, text: str) -> AIMessage | None:
        """'no, make car 3 blue instead', 'no, just hide it': a whole command after a correcting word
        is planned as it stands, and takes the last change back when it says so ('no', 'instead')."""
        lead = re.match(r"\s*(?:(?:no|nope|actually|wait|sorry|hmm|oh)[,!]?\s+)+", text, re.I)
        if not lead or CANCELLED_RE.search(text.lower()):  # "no wait, don't": nothing at all
            return None
        rest = re.sub(r"[,\s]*\binstead\b[.!]*\s*$", "", text[lead.end() :], flags=re.I)
        only = re.match(r"(?:just|only)\b", rest, re.I)
        rest = re.sub(r"^(?:just|only|rather|please)\s+", "", rest, flags=re.I)
        if should := SHOULD_BE_RE.fullmatch(rest):  # "no, car 3 should be orange"
            rest = f"make {should.group('who')} {should.group('what')}"
        elif colour_list(rest):  # "no, car 3 orange"
            rest = "make " + rest
        if not re.match(rf"{COMMAND_VERB}\b", rest, re.I):
            return None
        takes_back = (
            re.match(r"\s*(?:no|nope)\b", text, re.I) or re.search(r"\b(?:instead|rather)\b", text, re.I)
        ) and self.ctx.get("last_change_correctable")
        ctx = self.ctx
        if takes_back:  # planned on the scene before the last change: what it removed is there again
            last = [t["partner_id"] for t in ctx.get("last_tasks") or []]
            last = list(dict.fromkeys(i for i in last if i not in (None, "all")))
            back = [{"id": i} for i in last if i not in self.ids]
            ctx = {**ctx, "scene": {**(ctx.get("scene") or {}), "partners": [*self.partners, *back]}}
            if last and re.search(r"\b(?:it|them)\b", rest, re.I):  # "no, just hide it": what it was about
                rest = re.sub(r"\b(?:it|them)\b", "car " + " and car ".join(last), rest, flags=re.I)
        answer = _Planner(ctx, self.forced).plan(rest)
        call = answer.tool_calls[0] if answer.tool_calls else None
        if takes_back and call and call["name"] == "plan_tasks":
            tasks = call["args"]["tasks"]
            if not only:  # "no, make car 3 orange" after a change to cars 3 and 7: car 7's part stays
                tasks = self.rest_of_last_change({t.get("partner_id") for t in tasks}) + tasks
            return _answer("plan_tasks", {**call["args"], "tasks": tasks, "revert_last": True})
        return answer

    def rest_of_last_change(self, corrected: set) -> list[dict]:
        """The last change's tasks for its other partners, when a correction is about some of them only
        (it takes the whole change back, so those are planned again); [] when it is about them all, or
        about others."""
        last = self.ctx.get("last_tasks") or []
        touched = {t.get("partner_id") for t in last} - {None}
        if "all" in touched or not (corrected - {None}) < touched:
            return []
        return [t for t in last if t.get("partner_id") not in corrected]

    def left_out_of_last_change(self, who: str) -> AIMessage | None:
        """'not car 4', 'except the suv' right after a change to several partners: that change
        without them (None when ``who`` names none of its partners)."""
        last = self.ctx.get("last_tasks") or []
        # "make all partners blue", "except the suv": the change to every partner, one by one
        last = [
            each
            for task in last
            for each in (
                [self.retargeted([task], "all", i)[0] for i in self.ids]
                if task.get("partner_id") == "all"
                else [task]
            )
        ]
        touched = {t.get("partner_id") for t in last} - {None}
        dropped = set(self.ids_in(who))
        if not (
            self.ctx.get("last_change_correctable") and len(touched) > 1 and dropped and dropped <= touched
        ):
            return None  # ("not car 3" after a change to car 3 alone: another partner, asked below)
        if dropped == touched:
            return _reply(
                f"That leaves nothing of the last change ({cars_words(sorted(touched))}); 'undo' takes it "
                "back. Nothing was changed."
            )
        tasks = [t for t in last if t.get("partner_id") not in dropped]
        return _answer("plan_tasks", {"tasks": tasks, "revert_last": True})

    def nothing_for(self, clause: str) -> AIMessage | None:
        """A clause that asks for nothing ('don't remove car 3'): what it names is what 'it' means in
        the next clause; a reply when it names a partner that is not there (it may have just gone)."""
        ids = explicit_ids(clause)
        gone = [i for i in ids if i not in self.ids]
        if gone:
            return _reply(
                f"Car {gone[0]} is not in the scene; if it was just removed, 'undo' brings it back. "
                "Nothing was changed."
            )
        self.clause_ids = ids or self.clause_ids
        return None

    def correct(self, lowered: str, *, keep_last: bool = False) -> AIMessage:
        """The last change re-aimed at another partner; ``keep_last``: done for it too ("and car 4 too")."""
        last = self.ctx.get("last_tasks") or []
        previous = sorted({t["partner_id"] for t in last if t.get("partner_id")})
        if not keep_last and self.ctx.get("last_change_correctable") is False:
            return _reply(
                "The last change was undone or redone, so there is no newest change to correct; say the "
                "whole command again for the partner you mean. Nothing was changed."
            )
        if not last or not previous:
            what = "repeat for another partner" if keep_last else "correct"
            return _reply(f"There is no previous change about a partner to {what}.")
        if len(previous) > 1 and not keep_last and ONLY_RE.search(lowered):  # "no, just the van"
            kept = [i for i in self.ids_in(lowered) if i in previous]
            if kept and len(kept) < len(previous):
                tasks = [t for t in last if t.get("partner_id") in (None, *kept)]
                return _answer("plan_tasks", {"tasks": tasks, "revert_last": True})
        if not keep_last and ONLY_RE.search(lowered) and set(self.ids_in(lowered)) == set(previous):
            return _reply(f"The last change was only about {cars_words(previous)}.")
        negated = re.findall(r"\bnot\s+(?:car|partner|vehicle)?\s*#?(\d+)\b", lowered)  # "not car 5, car 2"
        replaced = [i for i in negated if i in previous]
        if negated and not replaced and not keep_last:
            return _reply(f"The last change was not about car {negated[0]}. Nothing was changed.")
        if len(previous) > 1 and not replaced and not keep_last:
            return _reply(
                f"The last change was about {cars_words(previous)}; say which one "
                f"to change, e.g. 'not car {previous[0]}, car N'. Nothing was changed."
            )
        named = [i for i in explicit_ids(lowered) if i not in negated]
        if named and set(named) <= set(previous) and not self.forced:
            return _reply(f"The last change was already about {cars_words(named)}.")
        wanted = [i for i in named if i not in previous]
        if self.forced:
            wanted = list(self.forced)
        if not wanted:
            others = [p for p in self.partners if p["id"] not in previous]
            described = self.described(lowered)  # "no, the other truck", "I meant the black truck"
            if described is not None:
                others = [p for p in others if p in described]
            elif re.search(r"\bthe other (?:one|car|partner|vehicle)\b", lowered) and len(previous) == 1:
                kinds = {p.get("category") for p in self.partners if p["id"] in previous}
                alike = [
                    p for p in others if p.get("category") in kinds
                ]  # "no, the other one" after "the truck"
                others = alike if len(alike) == 1 else others
            if not others:
                return _reply("There is no other partner in the scene like that.")
            if len(others) > 1:
                return self.ask_which(others)
            wanted = [others[0]["id"]]
        old = (replaced or previous)[0]
        if keep_last:  # only what the last change did to the one partner, now for each other one
            tasks = [
                task
                for new in wanted
                for task in self.retargeted(last, old, new)
                if task.get("partner_id") == new
            ]
            return _answer("plan_tasks", {"tasks": tasks, "revert_last": False})
        return _answer("plan_tasks", {"tasks": self.retargeted(last, old, wanted[0]), "revert_last": True})

    @staticmethod
    def retargeted(tasks: list[dict], old: str, new: str) -> list[dict]:
        """``tasks`` with partner ``old``'s made partner ``new``'s."""
        out = []
        for item in tasks:
            instruction = re.sub(rf"\bpartner {re.escape(old)}\b", f"partner {new}", item["instruction"])
            out.append(
                {
                    **item,
                    "instruction": instruction,
                    "partner_id": new if item.get("partner_id") == old else item.get("partner_id"),
                }
            )
        return out

    def command(self, text: str, lowered: str) -> AIMessage:
        """The plan for one command (or one clause of it); ``self.understood`` says whether any part
        of it was read (an early answer is a reading: a question back or a reason why not)."""
        handled: set[str] = set()
        self.understood = True
        # Background stitching ------------------------------------------------------------
        if re.search(r"\bstitch\w*\b|\bsurround[- ]view from\b|\bpanorama from\b", lowered):
            rig = self.file_for(text, "rig")
            if rig is None and self.rig:
                rig = self.rig
            rigs = [f["id"] for f in self.files if f.get("kind") == "rig"]
            if rig is None and len(rigs) == 1:  # the only rig this session may use
                rig = rigs[0]
            if rig is None:
                choices = ", ".join(f["id"] for f in self.files if f.get("kind") == "rig") or "none"
                return _reply(f"Which rig should I stitch? Allowed rigs: {choices}.")
            method = stitch_method(lowered)
            self.task(
                "background_stitching", f"Stitch the surround view from rig '{rig}' with method {method}."
            )
            handled.add("stitch")
        # Load partners -------------------------------------------------------------------
        if re.search(r"\b(load|read|import|open)\b.*\bpartners?\b|\bpartners\s+(?:from|in)\b", lowered):
            source = self.file_for(text, "partners")
            if source is None:
                choices = ", ".join(f["id"] for f in self.files if f.get("kind") == "partners") or "none"
                return _reply(f"Which partners file? Allowed partners files: {choices}.")
            self.task("relative_pose", f"Load partners from file '{source}'.")
            handled.add("load")
        several = re.search(
            rf"\b{ADD_VERB}\s+(?:two|three|four|five|several|some|a few|\d+)\s+(?:[a-z]+\s+)?{VEHICLE}s\b",
            lowered,
        )
        if several:  # "add two white sedans 30 m ahead": where would each one go?
            return _reply(ONE_AT_A_TIME)
        # A partner defined by GPS ------------------------------------------------------------
        gps = gps_from(text)
        defined = re.search(
            rf"\b{VEHICLE}\s*(?:car\s*|vehicle\s*)?#?\s*(\d+)\s+(?:is|as)\s+(?:an?\s+|the\s+)?(.*?)\s+(?:at|located|positioned|on)\b",
            text,
            re.I,
        ) or re.search(  # "car 7: black bus, 39.95715, ...", "partner 6, a white sedan at ..."
            rf"\b{VEHICLE}\s*(?:car\s*|vehicle\s*)?#?\s*(\d+)\s*[:,]\s*(?:is\s+)?(?:an?\s+|the\s+)?"
            rf"([a-z][a-z ]*?)\s*(?:,\s*)?(?:\b(?:at|located(?:\s+at)?|gps|position)\b\s*[:=]?\s*)?"
            rf"(?:\blat(?:itude)?\b\s*[:=]?\s*)?\(?\s*{NUM}",  # "car 9: white van, lat 39.95 lon ..."
            text,
            re.I,
        )
        if gps is not None:
            ids = [defined.group(1)] if defined else explicit_ids(text)
            ident = ids[0] if ids else self.next_id()
            existing = None if defined else self.added_again(ident, lowered)
            if existing is not None:
                return existing
            added = re.search(  # "add a red bus at 39.95715, 116.3109"
                rf"\b{ADD_VERB}\s+(?:an?\s+|the\s+)?([a-z][a-z ]*?)\s+(?:at|located)\b",
                text,
                re.I,
            )
            said = defined.group(2) if defined else (added.group(1) if added else "")
            description = partner_words(said, text)
            self.define(ident, description, text, lowered)
            self.task(
                "relative_pose",
                f"Place partner {ident}{self.tags(description)} at GPS {_fmt(gps[0])}, {_fmt(gps[1])}"
                f"{orientation_words(text)}.",
                ident,
            )
            handled.add("define")
        # A partner added by its offset from the ego -----------------------------------------
        offset = offset_from(text)
        adding = re.search(rf"\b{ADD_VERB}\b", lowered) and "define" not in handled
        if offset is None and adding:  # "add a white suv 15 ahead and 3 left": metres
            offset = offset_from(text := metres_said(text))
            lowered = text.lower()
        if offset is None and adding and re.search(PLACE_WORDS, lowered) and not re.search(r"\d", lowered):
            return ask_place(
                "How far, and which way? Say it in metres: '20 m ahead', '8 m behind us' or '30 m ahead and "
                "5 m to the left' (or its GPS position)."
            )
        stated = rf"\b{VEHICLE}\s*(?:car\s*|vehicle\s*)?#?\s*\d+\s+is"  # "car 9 is a blue bus 15 m behind us"
        relative_to = re.search(
            rf"\b(?:of|from|next to|beside|near|behind)\s+"
            rf"(?:(?:the\s+)?{VEHICLE}\s*(?:#\s*)?\d+|it\b|that one\b)",
            lowered,
        )
        if offset is not None and "define" not in handled and relative_to:
            return _reply(
                "I can place a partner only relative to our car (metres ahead or behind, left or right of "
                "the ego), not relative to another partner. Nothing was changed."
            )
        # "another one 10 m behind" (a bare "another 5 m" moves the last partner again)
        verbless_another = re.match(r"\s*(?:and\s+|then\s+)?another one\b", lowered)
        if (
            offset is not None
            and "define" not in handled
            and (re.search(rf"\b{ADD_VERB}\b|{stated}", lowered) or verbless_another)
        ):
            facing_said = facing_from(lowered)  # "facing 90 degrees to our right" is no place
            place_words = re.sub(r"\bfac(?:e|es|ing)\b.*", "", lowered) if facing_said else lowered
            side_only = SIDE_ONLY_RE.search(place_words) if offset_axes(text)[1] is None else None
            if side_only:  # "25 m ahead on the left": how far to the left?
                side = side_only.group(1) or side_only.group(2)
                return ask_place(f"How far to the {side}? Say it in metres: '3 m'.")
            ids = explicit_ids(text)
            ident = ids[0] if ids else self.next_id()
            existing = None if re.search(stated, lowered) else self.added_again(ident, lowered)
            if existing is not None:
                return existing
            added = re.search(
                rf"(?:\b{ADD_VERB}|{stated}|^\s*(?:and\s+|then\s+)?(?=another one))"
                rf"\s*(?:an?\s+|the\s+)?(.*?)"
                rf"\s+{NUM}\s*(?:m|metres|meters)\b",
                text,
                re.I,
            )
            description = re.sub(r"\s+", " ", added.group(1)).strip() if added else ""
            description = re.sub(rf"\b(?:as\s+)?{VEHICLE}\s*#?\d+\b", "", description, flags=re.I).strip()
            if re.search(
                rf"\b{VEHICLE}\b.*\band\b.*\b{VEHICLE}\b", description, re.I
            ):  # "a suv and a van 20 m"
                return _reply(ONE_AT_A_TIME)
            if SAME_AGAIN_RE.fullmatch(description.lower()):  # "add another one 10 m behind"
                description = self.last_described()
                if not description:
                    return _reply(
                        "Another what? Say its kind: 'add another white sedan 10 m ahead'. "
                        "Nothing was changed."
                    )
            elif description.lower() not in GENERIC_WORDS:  # ("an ambulance": the asset agent says no)
                description = partner_words(description, text) or description
            else:
                description = partner_words("", text)
            self.define(ident, description, text, lowered)
            self.task(
                "relative_pose",
                f"Place partner {ident}{self.tags(description)} {ego_place(*offset)} of the ego"
                f"{orientation_words(text)}.",
                ident,
            )
            handled.add("define")
        # A partner turned in place ------------------------------------------------------------
        at_another = AT_ANOTHER_RE.search(lowered) or AS_ANOTHER_RE.search(lowered)  # aimed, below
        turn = TURN_RE.search(lowered) or FACING_RE.search(lowered) or TURN_IT_RE.match(lowered)
        if turn and "define" not in handled and not at_another:
            answer = self.turn(lowered, turn)
            if answer is not None:
                return answer
            handled.add("turn")
        # A partner turned to a heading or towards us: "turn car 4 to face north", "car 4 faces us"
        aimed = orientation_from(lowered) or FACE_ANOTHER_RE.search(lowered) or at_another
        if aimed and not handled & {"define", "turn"} and offset is None and not re.search(ADD_VERB, lowered):
            answer = self.aim(lowered)
            if answer is not None:
                return answer
            handled.add("turn")
        # A partner moved: by an offset from where it is, or to a place ("move it to 20 m ahead") ---
        radial = RADIAL_RE.search(lowered)
        if (offset is not None or radial) and "define" not in handled and re.search(MOVE_VERB, lowered):
            answer = self.move(lowered, radial)
            if answer is not None:
                return answer
            handled.add("move")
        if "define" in handled:
            sizes = size_from(text)
            ident = self.new_ids[-1]
            if sizes:
                dims = " by ".join(_fmt(sizes[k]) for k in ("length_m", "width_m", "height_m") if k in sizes)
                if len(sizes) == 3:
                    self.task("perspective", f"Box partner {ident} with size {dims} m.", ident)
                else:
                    parts = ", ".join(f"{k.split('_')[0]} {_fmt(v)} m" for k, v in sizes.items())
                    self.task("perspective", f"Box partner {ident} with {parts}.", ident)
            elif not NO_BOX_RE.search(lowered):  # else boxed, with its category's typical size
                self.task("perspective", f"Box partner {ident}.", ident)
            description = self.descriptions.get(ident, "")
            if description:
                self.task(
                    "asset_management",
                    f"Choose the 3D asset for partner {ident} matching '{description}'.",
                    ident,
                )
        # Hide from the picture (kept in the scene), or draw again --------------------------------
        hide = re.search(HIDE_RE, lowered)
        again = re.search(SHOW_AGAIN_RE, lowered)
        keep_drawn = re.search(rf"\b{_KEEP_DRAWN}", lowered)
        if keep_drawn:
            hide, again = None, hide  # "don't hide car 3": drawn, as it is or again
        seen_through = re.search(THROUGH_OCCLUDERS + r"|see[- ]?through", lowered)
        # "show the hidden car again": the one the user hid, else the one a building hides
        hidden_word_taken = False
        if (hide or again) and (not seen_through or BEHIND_AS_DESCRIPTION_RE.search(lowered)):
            taken_out = [p for p in self.partners if p.get("shown") is False]
            hidden_word_taken = bool(HIDDEN_RE.search(lowered)) and not explicit_ids(lowered)
            if again and not hide and taken_out and hidden_word_taken:
                many = len(taken_out) > 1 and not (PLURAL_RE.search(lowered) or ALL_RE.search(lowered))
                if self.forced:  # the answer to which of them
                    targets = list(self.forced)
                else:
                    targets = self.ask_which(taken_out) if many else [p["id"] for p in taken_out]
            else:
                pronoun = re.search(r"\b(?:them|those|both)\b", lowered) or PRONOUN_RE.search(lowered)
                targets = self.resolve(lowered)
                plural = bool(pronoun) and pronoun.group(0) in ("them", "those", "both")
                drawn = isinstance(targets, list) and not any(map(self.user_hidden, targets))
                one_of_them = plural and isinstance(targets, list) and len(targets) < len(taken_out)
                if again and not hide and taken_out and pronoun and (drawn or one_of_them or self.forced):
                    # "show it again" when 'it' is in the picture: the one taken out (which, of several?);
                    # "show them again": all taken out
                    many = len(taken_out) > 1 and not plural
                    if self.forced:  # the answer to which of them
                        targets = list(self.forced)
                    else:
                        targets = self.ask_which(taken_out) if many else [p["id"] for p in taken_out]
            if isinstance(targets, AIMessage):
                return targets
            if not targets:
                return _reply("There are no partners yet.")
            gone = [i for i in targets if i != "all" and i not in self.ids]
            if gone:
                return self.no_such(gone, "; if you removed it, 'undo' brings it back.")
            for ident in targets:
                if hide:
                    self.task("foreground_rendering", f"Hide partner {ident} from the picture.", ident)
                elif not keep_drawn or self.user_hidden(ident):  # "don't hide car 3" when it is: drawn again
                    self.show_again(ident)
            if keep_drawn and not self.tasks:
                return _reply(f"OK, {cars_words(targets)} stays in the picture; nothing was changed.")
            handled.add("hide")
        # Remove --------------------------------------------------------------------------
        if re.match(r"^\s*(?:never ?mind|forget (?:it|that)|cancel|nothing)\b", lowered):
            return _reply("OK, nothing was changed ('undo' takes back the last change).")
        if (
            "hide" not in handled
            and re.search(r"\b(remove|delete|erase|drop|forget|get rid of)\b|\btake\b.*\bout\b", lowered)
            and not re.search(
                r"\b(?:remove|delete|drop|forget|get rid of)\s+(?:the\s+|its\s+|car\s*#?\d+'s\s+)?"
                r"(?:transparency|opacity|see-?through|x-?ray|box|boxes|marks?|colou?rs?|models?|highlight)\b",
                lowered,
            )
        ):
            # remove_partner takes one id: "all" becomes one task per partner (undo brings them back)
            everyone = (
                every_partner(lowered)
                and not explicit_ids(text)
                and not self.forced
                and not EXCEPT_RE.search(lowered)
            )
            targets = [p["id"] for p in self.partners] if everyone else self.resolve(lowered, allow_all=False)
            if isinstance(targets, AIMessage):
                return targets
            if not targets:
                return _reply("There are no partners to remove.")
            for ident in targets:
                self.task("relative_pose", f"Remove partner {ident}.", ident)
            handled.add("remove")
        # Every hidden partner -----------------------------------------------------------------
        if (
            HIDDEN_RE.search(lowered)
            and not hidden_word_taken
            and not BEHIND_AS_DESCRIPTION_RE.search(lowered)
            and re.search(
                r"\b(every|all|each|any)\b|\b(?:hidden|occluded)\s+(?:partners|cars|vehicles|ones)\b", lowered
            )
        ):
            ids = self.hidden_ids()
            taken_out = [i for i in self.ids if self.user_hidden(i)]
            if taken_out and not re.search(r"\bbehind\b|\bbuildings?\b|\bthrough\b|\boccluded\b", lowered):
                # "show the hidden ones" after "hide car 3": those taken out are hidden too; each is
                # shown as it can be (drawn again, or through the building that hides it)
                for ident in dict.fromkeys([*taken_out, *ids]):
                    self.show_again(ident)
                handled.add("see_through")
            elif not ids:
                return _reply(self.none_hidden())
            else:
                for ident in ids:
                    self.task("view_change", f"Compute the render view of partner {ident}.", ident)
                    self.task("foreground_rendering", f"Show partner {ident} through occluders.", ident)
                handled.add("see_through")
        # See-through -------------------------------------------------------------------------
        elif re.search(
            THROUGH_OCCLUDERS
            + r"|see[- ]?through"
            + (
                ""
                if hidden_word_taken
                else r"|\b(?:show|see|reveal)\b(?:\s+me)?\s+(?:the\s+)?hidden\s+(?:car|one|partner|vehicle)\b"
            ),
            lowered,
        ) and not BEHIND_AS_DESCRIPTION_RE.search(lowered):
            targets = self.resolve(lowered)
            if isinstance(targets, AIMessage):
                return targets
            if not targets:
                return _reply("There are no partners to show yet; place one first.")
            # "more see-through" is a degree of transparency (below); it also turns see-through
            # on for a partner not shown so yet, and is no request to show one again
            degree_only = re.search(r"\b(?:more|less)\s+see[- ]?through\b", lowered) and not re.search(
                THROUGH_OCCLUDERS, lowered
            )
            stop = re.search(
                r"\b(?:no longer|stop|don't|do not|not|never|disable|without)\b|\bno more\b"
                r"|\b(?:turn|switch|shut)\s+(?:\w+\s+){0,4}?off\b|\boff\b",
                before_exception(lowered),  # "... but not car 2" excludes car 2; it is no "stop"
            )
            for ident in targets:
                if stop and not degree_only:
                    self.task(
                        "foreground_rendering", f"Stop showing partner {ident} through occluders.", ident
                    )
                    continue
                if degree_only and self.shown_through(ident):
                    continue
                self.task("view_change", f"Compute the render view of partner {ident}.", ident)
                self.task("foreground_rendering", f"Show partner {ident} through occluders.", ident)
            handled.add("see_through")
        # Asset model -------------------------------------------------------------------------
        pairs = list(MODEL_PAIR_RE.finditer(lowered))
        if len(pairs) > 1 and "define" not in handled:  # "the milk truck model for the van and the sedan ..."
            for pair in pairs:
                targets = self.resolve(pair.group("target"), allow_all=False)
                if isinstance(targets, AIMessage):
                    return targets
                for ident in targets:
                    self.task(
                        "asset_management",
                        f"Use the '{pair.group('model')}' model for partner {ident}.",
                        ident,
                    )
            handled.add("asset")
        model = None if "asset" in handled else model_phrase(lowered)
        if model and model.group(1).strip().removeprefix("the ") in COMPASS:  # "turn car 3 to the north"
            model = None
        if model and "define" not in handled:
            description = model.group(1).strip()
            # the partner is described outside the model's own words ("use the milk truck model for it")
            before = re.sub(r"\b(?:the|an?)\s*$", "", lowered[: model.start(1)])  # its article is the model's
            outside = before + " " + lowered[model.end(1) :]
            everyone = every_partner(outside) and not explicit_ids(outside) and not EXCEPT_RE.search(outside)
            targets = list(self.ids) if everyone else self.resolve(outside, allow_all=False)
            if isinstance(targets, AIMessage):
                return targets
            if not targets:
                return _reply("There are no partners yet to give a model to.")
            own_kind = re.fullmatch(
                r"(?:the\s+|its\s+|their\s+)?(?:default|original|normal|standard|usual|own|plain)",
                description,
            )
            known = {p["id"]: p for p in self.partners}
            for ident in targets:
                if own_kind and ident in known:  # "use the default model again": its own kind's model
                    description = known[ident].get("category") or "car"
                self.task("asset_management", f"Use the '{description}' model for partner {ident}.", ident)
            handled.add("asset")
        # Colour --------------------------------------------------------------------------
        # a colour inside the model's description ("use the red truck model") is the model's, and
        # one that picks the partner ("make the black truck 50 % transparent") is no paint job
        if "asset" not in handled:
            about = lowered
        elif model is not None:
            about = lowered[: model.start()] + " " + lowered[model.end() :]
        else:  # models for several partners
            about = MODEL_PAIR_RE.sub(" ", lowered)
        painted = re.sub(rf"\bthe\s+[a-z]+\s+(?=(?:ones?|{VEHICLE}s?)\b)", "the ", about)
        bare = re.fullmatch(  # "car 3 red please": a partner and a colour, no verb
            rf"\s*(?:please\s+)?(?:{VEHICLE}\s*(?:#\s*)?\d+|it|the\s+[a-z]+(?:\s+one)?)"
            r"\s+(?:in\s+)?[a-z ]+?\s*(?:please)?[.!]*\s*",
            painted,
        )
        if "define" not in handled and (
            re.search(PAINT_WORDS if "turn" in handled else rf"{PAINT_WORDS}|\bturn\b", painted) or bare
        ):
            colour = last_colour(before_exception(painted))  # "make car 1 red, not blue": red
            described = self.colour_by_description(about)
            if isinstance(described, AIMessage):
                return described
            if described:  # "make the van blue and the truck red"
                for ident, own_colour in described:
                    self.task("asset_management", f"Paint partner {ident} {own_colour}.", ident)
                handled.add("colour")
            elif colour is not None:
                targets = self.resolve(about)
                if isinstance(targets, AIMessage):
                    return targets
                if not targets:
                    return _reply("There are no partners yet to paint.")
                own = colour_per_partner(painted) if len(targets) > 1 else {}
                for ident in targets:
                    self.task("asset_management", f"Paint partner {ident} {own.get(ident, colour)}.", ident)
                handled.add("colour")
        # Transparency ------------------------------------------------------------------------
        share = re.search(rf"({NUM})\s*(?:%|percent|per cent)", lowered)
        if (
            share
            and float(share.group(1)) > 100
            and re.search(r"transparen|opa(?:que|city)|see[- ]?through", lowered)
        ):
            return _reply(
                f"{share.group(1)} % is more than there is: transparency and opacity go from 0 to 100 %. "
                "Nothing was changed."
            )
        amount = None
        absolute = re.search(
            rf"\b(opacity|transparency)\b.*?(?:\bto\b|=|:|\bat\b)\s*({NUM})\s*(%)?", lowered
        ) or re.search(rf"\b(opacity|transparency)\s+({NUM})\s*(%)?", lowered)
        worded = None if absolute else opacity_in_words(lowered)
        if absolute:
            value = float(absolute.group(2)) / (
                100 if absolute.group(3) or float(absolute.group(2)) > 1 else 1
            )
            opacity = value if absolute.group(1) == "opacity" else 1 - value
        elif worded is not None:
            opacity = worded
        if absolute or worded is not None:  # "opacity 0", "100% transparent": the least there is
            opacity = min(1.0, max(MIN_OPACITY, opacity))
        elif re.search(
            r"\b(more|less)\s+(transparent|see[- ]through|opaque|solid|faded)\b|\bfade\b|"
            + SLIGHTLY_TRANSPARENT
            + "|"
            + OPACITY_CHANGE,
            lowered,
        ):
            more = re.search(
                r"\bmore\s+(transparent|see[- ]through|faded)\b|\bless\s+(opaque|solid)\b|\bfade\b|"
                + SLIGHTLY_TRANSPARENT
                + r"|\b(?:increase|raise|boost)\s+(?:\S+\s+){0,2}?transparency\b"
                r"|\b(?:decrease|reduce|lower|drop)\s+(?:\S+\s+){0,2}?opacity\b",
                lowered,
            )
            by = re.search(rf"({NUM})\s*(?:%|percent|per cent)\s+(?:more|less)\b", lowered)  # "50% more ..."
            amount = (
                float(by.group(1)) / 100
                if by
                else 0.1
                if re.search(r"\b(a bit|a little|slightly|a touch|tiny bit|little bit)\b", lowered)
                else (0.3 if re.search(r"\b(much|a lot|far)\b", lowered) else 0.2)
            )
            amount = -amount if more else amount
        if absolute or worded is not None or amount is not None:
            targets = self.resolve(lowered)
            if isinstance(targets, AIMessage):
                return targets
            if not targets:
                return _reply("There are no partners yet.")
            for ident in targets:
                if absolute or worded is not None:
                    self.task(
                        "foreground_rendering",
                        f"Set the opacity of partner {ident} to {_fmt(round(opacity, 3))}.",
                        ident,
                    )
                else:
                    word = "more transparent" if amount < 0 else "more opaque"
                    self.task(
                        "foreground_rendering", f"Make partner {ident} {word} by {_fmt(abs(amount))}.", ident
                    )
            handled.add("opacity")
        # Box alone ----------------------------------------------------------------------------
        if not handled & {"define", "load"} and re.search(r"\bbox(?:es)?\b", lowered):
            targets = self.resolve(lowered)
            if isinstance(targets, AIMessage):
                return targets
            if not targets:
                return _reply("There are no partners to box yet.")
            sizes = size_from(text)
            for ident in targets:
                if ident == "all":
                    self.task("perspective", "Box all partners.", "all")
                elif len(sizes) == 3:
                    dims = " by ".join(_fmt(sizes[k]) for k in ("length_m", "width_m", "height_m"))
                    self.task("perspective", f"Box partner {ident} with size {dims} m.", ident)
                else:
                    self.task("perspective", f"Box partner {ident}.", ident)
            handled.add("box")
        # Render view alone ---------------------------------------------------------------------
        if not handled and re.search(r"\b(view ?point|render view|viewing angle)\b", lowered):
            targets = self.resolve(lowered)
            if isinstance(targets, AIMessage):
                return targets
            for ident in targets:
                self.task("view_change", f"Compute the render view of partner {ident}.", ident)
            handled.add("view")
        # Only these in the picture: "only show car 1", "show only the trucks" ---------------------
        if not handled and ONLY_SHOW_RE.search(lowered):
            targets = self.resolve(lowered)
            if isinstance(targets, AIMessage):
                return targets
            kept = self.ids if targets == ["all"] else targets
            for ident in self.ids:
                if ident in kept and self.user_hidden(ident):
                    self.show_again(ident)
                elif ident not in kept and not self.user_hidden(ident):
                    self.task("foreground_rendering", f"Hide partner {ident} from the picture.", ident)
            if not self.tasks:
                return _reply("Nothing to change: only those partners are in the picture.")
            handled.add("hide")
        # Mark / show alone ----------------------------------------------------------------------
        if not handled and re.search(r"\b(mark|show|locate|find|where is|highlight)\b", lowered):
            targets = self.resolve(lowered)
            if isinstance(targets, AIMessage):
                return targets
            if not targets:
                return _reply("There are no partners yet; tell me where one is (GPS or metres ahead/left).")
            shown_word = re.search(r"\b(?:show|see|display)\b", lowered)
            if targets == ["all"] and shown_word and any(self.user_hidden(i) for i in self.ids):
                targets = [i for i in self.ids if self.user_hidden(i)]  # "show all partners": those hidden
            for ident in targets:
                if self.user_hidden(ident) or (
                    shown_word and ident in self.hidden_ids() and not self.shown_through(ident)
                ):
                    self.show_again(ident)  # drawn again, or seen through the building that hides it
                else:
                    self.task("relative_pose", f"Re-measure partner {ident} on the panorama.", ident)
            handled.add("mark")
        if not handled and re.search(MOVE_VERB, lowered):
            return ask_place(MOVE_QUESTION)
        self.understood = bool(handled)
        if not self.tasks:
            return _reply(f"I did not understand {text[:80]!r}. {HELP}")
        return _answer("plan_tasks", {"tasks": self.tasks})

    def turn(self, lowered: str, turn: re.Match) -> AIMessage | None:
        """The tasks of 'turn car 2 around' (180), 'rotate it 90 degrees to the left', 'turn the van
        right' (90): clockwise seen from above unless it says left or anticlockwise."""
        groups = turn.groupdict()
        degrees = 180.0 if groups.get("around") or "deg" not in groups else _num(groups["deg"] or "90")
        if groups.get("bit"):
            degrees = SLIGHT_TURN_DEG
        way = groups.get("way") or groups.get("side") or groups.get("bitway") or "clockwise"
        anticlockwise = (way == "left" or way.startswith(("anti", "counter", "ccw"))) != (degrees < 0)
        degrees = abs(degrees)
        if not 0 < degrees <= 360:
            return _reply(
                "Say how far to turn it, in degrees up to 360 ('turn car 2 90 degrees'). Nothing was changed."
            )
        who = groups.get("who") or "it"
        if degrees == 360:
            return _reply(f"A full turn leaves {who} as it is. Nothing was changed.")
        if who.startswith("the ") and self.described(who) is None:  # "turn the view around"
            return _reply(
                f"No partner fits '{who}'; I can turn partners ('turn car 2 around'). Nothing was changed."
            )
        targets = self.resolve(who)
        if isinstance(targets, AIMessage):
            return targets
        if not targets:
            return _reply("There are no partners to turn yet.")
        if targets == ["all"]:
            targets = list(self.ids)
        for ident in targets:
            if ident not in self.ids and ident not in self.new_ids:  # "add a van ... and turn it around"
                return self.no_such([ident])
            how = f"{_fmt(degrees)} degrees {'anticlockwise' if anticlockwise else 'clockwise'}"
            self.task("relative_pose", f"Turn partner {ident} by {how}.", ident)
        return None

    def aim(self, lowered: str) -> AIMessage | None:
        """The tasks of 'turn car 4 to face north' / 'set its heading to 90' (a heading from north)
        and 'make the van face us' / '... face away from us' (towards or away from our car)."""
        said_again = re.search(r"[,;]\s*(?:no|sorry|i mean|i meant)[,!]?\s+", lowered)
        way = lowered[said_again.end() :] if said_again else lowered  # "face north, no, east": east
        facing = facing_from(way)
        bare = re.match(rf"\s*(?:the\s+)?({'|'.join(sorted(COMPASS, key=len, reverse=True))})\b", way)
        heading = heading_from(way) if bare is None else COMPASS[bare.group(1)]
        if facing is None and heading is None:
            way, facing, heading = lowered, facing_from(lowered), heading_from(lowered)
        as_another = re.search(
            r"\bsame\s+(?:way|direction|heading)\s+as\s+(?!us\b|me\b|our\b|the\s+ego\b)", way
        )
        if AWAY_FROM_ANOTHER_RE.search(lowered):  # not away from us: a way no tool turns to
            return _reply(
                "I can turn a partner to face another partner or the same way as it, not away from it "
                "('turn car 4 to face car 3', then 'turn it around'). Nothing was changed."
            )
        other = AT_ANOTHER_RE.search(way) or AS_ANOTHER_RE.search(way)
        if other and FACING_ASKED_RE.match(lowered):  # "does car 4 face car 1?"
            return self.faces_another(lowered, other)
        if other and said_again:  # "turn car 4 to face car 2, sorry, I mean face car 3"
            return _reply("Say it again in one go ('turn car 4 to face car 3'). Nothing was changed.")
        if other:  # "turn car 4 to face car 1"
            return self.aim_at_another(lowered, way, other)
        if (facing is None and heading is None) or as_another:  # "turn car 4 to face the building"
            return _reply(
                "I can turn a partner to a heading ('face north', 'heading 90'), towards or away from our "
                "car or another partner, or by degrees; not to face a place. Nothing was changed."
            )
        if FACING_ASKED_RE.match(lowered) and ANY_PARTNER_RE.search(lowered) and not explicit_ids(lowered):
            # "are any partners facing us?": every partner, not the one talked about last
            yes = [p for p in self.partners if self.facing_verdict(p, facing, heading) == "yes: "]
            named = next((name for name, deg in COMPASS.items() if deg == heading and " " not in name), None)
            words = facing[1] if facing else named or f"{_fmt(heading)} degrees from north"
            n = len(self.partners)
            if not yes:
                return _reply(f"No: none of the {n} partners faces {words}.")
            listed, verb = "; ".join(self.label(p) for p in yes), "faces" if len(yes) == 1 else "face"
            if re.search(r"\b(?:all|every|each)\b", lowered):  # "do all cars face north?": each of them
                if len(yes) == n:
                    return _reply(f"Yes: all {n} partners face {words}.", about=[p["id"] for p in yes])
                return _reply(f"No: only {listed} {verb} {words}.", about=[p["id"] for p in yes])
            return _reply(f"Yes: {listed} {verb} {words}.", about=[p["id"] for p in yes])
        if FACING_ASKED_RE.match(lowered):  # "does car 1 face north?": its heading, nothing turned
            asked = self.resolve(lowered, allow_all=False)
            if isinstance(asked, AIMessage):
                return asked
            return _reply(self.about(asked, "heading", facing=facing, heading=heading), about=asked)
        targets = self.resolve(lowered[: said_again.start()] if said_again else lowered)
        if isinstance(targets, AIMessage):
            return targets
        if not targets:
            return _reply("There are no partners to turn yet.")
        how = f"to face {facing[1]}" if facing else f"to heading {_fmt(heading)} degrees"
        if re.search(
            r"\b(?:other|opposite|wrong)\s+(?:way|direction)\b(?!\s+(?:to|from|as)\s+(?:us|me|our))", way
        ):
            how = "by 180 degrees clockwise"  # "make car 3 face the other way": turned round
        for ident in self.ids if targets == ["all"] else targets:
            if ident not in self.ids and ident not in self.new_ids:
                return self.no_such([ident])
            self.task("relative_pose", f"Turn partner {ident} {how}.", ident)
        return None

    def faces_another(self, lowered: str, other: re.Match) -> AIMessage:
        """The answer to 'does car 4 face car 1?' / 'is car 3 facing the same way as the van?'."""
        target, partner = (self.one_known(t) for t in (other.group("other"), lowered[: other.start("other")]))
        if isinstance(target, AIMessage) or isinstance(partner, AIMessage):
            return target if isinstance(target, AIMessage) else partner
        asked = [partner["id"]]
        _, yaw, _ = self.orientation_of(partner)
        same = other.re is AS_ANOTHER_RE
        a, b = self.label(partner), self.label(target)
        if same:
            aim, tolerance = self.orientation_of(target)[1], 22.5
        else:
            here, there = partner.get("ego_xy"), target.get("ego_xy")
            aim = bearing_deg(here, there) if here and there else None
            tolerance = FACING_TOLERANCE_DEG
        if yaw is None or aim is None:
            return _reply(f"I cannot tell which way {a} faces.", about=asked)
        off = _fmt(round(degrees_apart(yaw, aim)))
        if degrees_apart(yaw, aim) <= tolerance:
            said = f"Yes: {a} faces {'the same way as ' if same else ''}{b} (within {off} degrees)."
        else:
            said = (
                f"No: {a} and {b} face {off} degrees apart."
                if same
                else f"No: {a} faces {off} degrees away from {b}."
            )
        return _reply(said, about=asked)

    def one_known(self, text: str) -> dict | AIMessage:
        """The one partner of the scene ``text`` names, else the question back or the reply."""
        found = self.resolve(text, allow_all=False)
        if isinstance(found, AIMessage):
            return found
        if len(found) != 1 or found[0] not in self.ids:
            return self.no_such(found[:1] or ["?"])
        return next(p for p in self.partners if p["id"] == found[0])

    def aim_at_another(self, lowered: str, way: str, other: re.Match) -> AIMessage | None:
        """The tasks of 'turn car 4 to face car 1' / 'point car 3 at the van' (towards another
        partner) and 'turn car 4 the same way as car 1' (as it faces)."""
        faced = self.resolve(other.group("other"), allow_all=False)
        if _called(faced) == "ask_user":  # the turned partner may ask; this one is said again
            return _reply(f"Which partner do you mean by '{other.group('other')}'? Nothing was changed.")
        if isinstance(faced, AIMessage):
            return faced
        if len(faced) != 1:
            return _reply("Name one partner to face, e.g. 'turn car 4 to face car 1'. Nothing was changed.")
        (target,) = faced
        if target not in self.ids:
            return self.no_such([target])
        start = len(lowered) - len(way) + other.start("other")
        subject = lowered[:start]
        if not (explicit_ids(subject) or PRONOUN_RE.search(subject) or self.described(subject)):
            # "point the camera at car 3": no partner to turn (the one talked about last is no guess)
            return _reply(
                f"Which partner should face car {target}? Say e.g. 'turn car 4 to face car {target}'. "
                "Nothing was changed."
            )
        turned = self.resolve(subject)
        if isinstance(turned, AIMessage):
            return turned
        turned = [i for i in (self.ids if turned == ["all"] else turned) if i != target]
        if not turned:
            return _reply(f"Car {target} cannot be turned to face itself. Nothing was changed.")
        same = other.re is AS_ANOTHER_RE
        for ident in turned:
            if ident not in self.ids:
                return self.no_such([ident])
            how = "the same way as" if same else "to face"
            self.task("relative_pose", f"Turn partner {ident} {how} partner {target}.", ident)
        return None

    def move(self, lowered: str, radial: re.Match | None) -> AIMessage | None:
        """The tasks of 'move car 3 5 m forward' (an offset from where it is), 'move it to 20 m
        ahead' (a place; an axis it does not name stays as it is) or 'move the truck 4 m closer';
        'move car 2 back 3 m and car 4 forward 3 m': each part with its own partner and distance."""
        parts = [p for p in re.split(r"\s*(?:,\s*and|,|\band\b|\bthen\b)\s*", lowered) if p.strip()]
        names = [bool(explicit_ids(p) or self.described(p)) for p in parts]
        if len(parts) > 1 and all(names) and all(DIRECTION_RE.search(p) for p in parts):
            distances = [found.group(0) for p in parts if (found := DISTANCE_RE.search(p))]
            if distances:  # (with none, how far is asked below)
                # "move car 1 forward and car 2 back by 2 m": the distance said once is each one's
                parts = [p if DISTANCE_RE.search(p) else f"{p} by {distances[-1]}" for p in parts]
                for part in parts:
                    if (answer := self.move(part, RADIAL_RE.search(part))) is not None:
                        return answer
                return None
        said_again = re.search(r"[,;]\s*(?:no|sorry|i mean|i meant)(?:\s+wait)?[,!]?\s+(?=.*\d)", lowered)
        if said_again:  # "move car 1 3 m to the left, no, 3 m to the right": the way said last
            head = lowered[: said_again.start()]
            where = lowered[said_again.end() :]
            first = DISTANCE_RE.search(head)
            way = DIRECTION_RE.search(head) if not DIRECTION_RE.search(where) else None
            where = f"{where} {way.group(0)}" if way else where  # "..., no wait, 3 m": still forward
            return self.move(f"{head[: first.start()] if first else head} {where}", RADIAL_RE.search(where))
        targets = self.resolve(lowered)
        if isinstance(targets, AIMessage):
            return targets
        if not targets:
            return _reply("There are no partners to move yet.")
        known = {p["id"]: p for p in self.partners}
        if targets == ["all"]:  # each by the same offset from where it is
            targets = list(known)
        to_place = re.search(rf"\b(?:to|at)\s+(?:be\s+)?{NUM}\s*{LENGTH_UNIT}\b", lowered)
        # the instruction holds what was asked, not where that puts this partner: a correction
        # ("car 4 instead") or "and car 2 too" moves the other partner the same way from its own place
        if to_place:
            verb, how = "Place", f"{ego_place(*offset_axes(lowered))} of the ego."
        elif radial:
            way = "closer" if radial.group(2).lower().startswith(CLOSER_WORDS) else "further away"
            verb, how = "Move", f"{_fmt(float(radial.group(1)))} m {way}."
        elif (offset := offset_from(lowered)) is not None:
            verb, how = "Move", f"by {ego_place(*offset)}."
        else:
            return ask_place(MOVE_QUESTION)
        for ident in targets:
            if ident not in known:
                return self.no_such([ident])
            self.task("relative_pose", f"{verb} partner {ident} {how}", ident)
        return None

    def user_hidden(self, ident: str) -> bool:
        """Whether the user hid partner ``ident`` (every partner, for "all") from the picture."""
        chosen = [p for p in self.partners if ident in ("all", p["id"])]
        return bool(chosen) and all(p.get("shown") is False for p in chosen)

    def show_again(self, ident: str) -> None:
        """'show car 2 again', 'make car 5 visible': a partner the user hid is drawn again; one that
        is in the picture but hidden behind a building is shown through it."""
        if ident != "all" and not self.user_hidden(ident) and ident in self.hidden_ids():
            self.task("view_change", f"Compute the render view of partner {ident}.", ident)
            self.task("foreground_rendering", f"Show partner {ident} through occluders.", ident)
        else:
            self.task("foreground_rendering", f"Show partner {ident} in the picture again.", ident)

    def define(self, ident: str, description: str, text: str, lowered: str) -> None:
        self.new_ids.append(ident)
        self.descriptions[ident] = description

    def added_again(self, ident: str, lowered: str) -> AIMessage | None:
        """'add car 3, a red sedan, 10 m ahead' when car 3 exists: said, not overwritten ('car 3 is a
        red sedan ...' and 'put car 3 10 m ahead' change car 3, as asked)."""
        partner = next((p for p in self.partners if p["id"] == ident), None)
        if partner is None or not re.search(r"\b(?:add|spawn|insert|create|new)\b", lowered):
            return None
        label = self.label(partner)
        return _reply(
            f"{label[0].upper() + label[1:]} already exists. To change it, say 'move car {ident} ...' or "
            f"'car {ident} is a ...'; to add a new partner, leave out the number (it becomes car "
            f"{self.next_id()}). Nothing was changed."
        )

    def last_described(self) -> str:
        """What 'another one' is: the partner this command added last, else the one 'it' is."""
        if self.new_ids:
            return self.descriptions.get(self.new_ids[-1], "")
        partner = next((p for p in self.partners if p["id"] == self.focus), None)
        if partner is None:
            return ""
        return " ".join(w for w in (partner.get("color"), partner.get("category")) if w)

    def tags(self, description: str) -> str:
        category = find_category(description) if description else None
        colour = find_colour(description) if description else None
        words = [w for w in (category, colour) if w]
        return f" ({', '.join(words)})" if words else ""

    def next_id(self) -> str:
        numbers = [int(i) for i in self.ids + self.new_ids if i.isdigit()]
        return str(max(numbers, default=0) + 1)


WHICH_PARTNER = "Which partner do you mean:"
CARRIED_RE = re.compile(r"Which partner do you mean for (['\"])(?P<command>.+?)\1:")
"""A 'which partner?' that carries the command an earlier answer completed ('move the truck 5 m forward')."""
ANY_PARTNER_RE = re.compile(
    r"\b(?:any|all|every|each)\s+(?:of\s+(?:the\s+)?)?(?:the\s+)?(?:partners?|cars?|vehicles?|ones?|of\s+them)\b"
)
"""'are any partners facing us?', 'do all cars face north?': asked of every partner."""
PLACE_CARRIED_RE = re.compile(r" \(for (['\"])(?P<command>.+?)\1\)$")
"""A 'how far?' that carries the command given as an answer to an earlier question."""
NOTHING_RE = re.compile(r"\W*(?:neither|none|cancel|never ?mind|forget it|nothing|no)\b", re.I)
"""An answer to a question back that calls the command off."""


def placed_by_answer(ctx: dict, command: str, answer: str) -> AIMessage:
    """The plan of a command whose place the planner asked for, completed by the user's answer. An
    answer that names a partner or reads as a command or question of its own ('car 2 should be 5 m
    back', 'where is car 3?', 'undo') is planned on its own, and the asking command is dropped; an
    answer that says neither gets a reply (asking again would loop), about the partner the command
    named, so that 'it' stays that one."""
    completed = None if explicit_ids(answer) else with_place(command, answer)
    if completed is not None:
        planned = _Planner(ctx).plan(completed)
        asked = planned.tool_calls[0]["args"] if _called(planned) == "ask_user" else None
        if asked is None:
            return planned
        if not PLACE_QUESTION_RE.match(asked["question"]):  # "which truck?": asked about the whole command
            carried = asked["question"].replace(WHICH_PARTNER, f"{WHICH_PARTNER[:-1]} for {completed!r}:", 1)
            return _answer("ask_user", {**asked, "question": carried}) if len(carried) <= 300 else planned
    elif NOTHING_RE.match(answer):
        return _reply("OK, nothing was changed.")
    elif explicit_ids(answer) or not (WAY_RE.search(answer) or DISTANCE_RE.search(answer)):
        own = _Planner(ctx)  # (a place that does not complete the command is no command of its own)
        planned = own.plan(answer)
        if own.understood:
            return planned
    planner = _Planner(ctx)
    named = [i for i in explicit_ids(command) if i in planner.ids]
    return _reply(
        f"I still do not know how far and which way from {answer!r}; nothing was changed. Say the whole "
        "command with its metres, for example 'add a white sedan 20 m ahead' or 'move car 3 5 m forward'.",
        about=named[:1],
    )


def resolve_answer(answer: str, ctx: dict, question: str = "") -> list[str]:
    """The partner ids a user's answer to 'which partner?' names: '3', 'car 3', 'the truck', 'car 2
    and car 4', or, among the partners the question offered, 'both', 'all of them', 'the second
    one'; [] when it names none."""
    planner = _Planner(ctx)
    offered = [i for i in explicit_ids(question) if i in planner.ids]
    text = answer.strip().lower()
    bare = re.fullmatch(r"#?\s*(\w+)[.!]?", text)
    if bare and bare.group(1) in planner.ids:
        return [bare.group(1)]
    ids = [i for i in explicit_ids(text) if i in planner.ids]
    if ids:
        return ids
    if offered and EVERY_OFFERED_RE.fullmatch(text):
        counted = re.search(r"\b(?:both|two|three|four|five|six)\b", text)
        said = (
            None
            if counted is None
            else 2
            if counted.group(0) == "both"
            else NUMBER_WORDS.index(counted.group(0))
        )
        return offered if said in (None, len(offered)) else []  # "both" of three names none
    hidden = [i for i in planner.hidden_ids() if i in offered]
    if len(hidden) == 1 and HIDDEN_RE.search(text):  # "the one behind the building"
        return hidden
    placed = planner.by_place(text, [p for p in planner.partners if p["id"] in offered])
    if placed is not None and len(placed) == 1:  # "the one behind us", "the nearest one"
        return [placed[0]["id"]]
    position = ANSWER_ORDINAL_RE.fullmatch(text)
    if offered and position:
        word = position.group(1)
        index = -1 if word == "last" else ORDINAL_WORDS.index(word) % 6
        return [offered[index]] if index < len(offered) else []
    described = planner.described(text if text.startswith(("the ", "both ", "all ")) else f"the {text}") or []
    if len(described) > 1 and offered:  # "the black one", among the ones offered
        described = [p for p in described if p["id"] in offered] if not PLURAL_RE.search(text) else described
    if len(described) == 1 or (described and PLURAL_RE.search(text)):
        return [p["id"] for p in described]
    return []


# ---------------------------------------------------------------------------- the specialists


def _partner_id(text: str) -> str | None:
    match = re.search(r"\bpartners?\s+(all|[\w-]+)\b", text, re.I)
    if match and match.group(1).lower() not in ("from", "with", "on", "to", "by", "matching"):
        return match.group(1)
    if ALL_RE.search(text):
        return "all"
    ids = explicit_ids(text)
    return ids[0] if ids else None


def _tags(text: str) -> dict:
    match = re.search(r"\(([^)]*)\)", text)
    out: dict[str, str] = {}
    if match:
        for word in (w.strip() for w in match.group(1).split(",")):
            if not word:
                continue
            if find_colour(word):
                out["colour"] = word
            else:
                out["category"] = word
    else:
        category, colour = find_category(text), find_colour(text)
        if category and category != "car":
            out["category"] = category
        if colour:
            out["colour"] = colour
    return out


def specialist_call(agent: str, instruction: str, ctx: dict) -> tuple[str, dict] | None:
    """The tool call one instruction asks of a specialist (None when it asks for nothing it can do)."""
    text = instruction.strip()
    lowered = text.lower()
    pid = _partner_id(text)
    if agent == "background_stitching":
        quoted = re.search(r"\brig\s+'([^']+)'", text)
        rig = quoted.group(1) if quoted else None
        if rig is None:
            paths = path_tokens(text)
            rig = paths[0] if paths else None
        if rig is None:
            ids = [f["id"] for f in ctx.get("files") or [] if f.get("kind") == "rig"]
            rig = next((i for i in ids if re.search(rf"\b{re.escape(i)}\b", lowered)), None)
        if rig is None:
            return None
        method = stitch_method(lowered)
        return "stitch_surround_view", {"rig": rig, "method": method}
    if agent == "relative_pose":
        if re.search(r"\b(load|read|import)\b", lowered):
            quoted = re.search(r"'([^']+)'", text)
            paths = path_tokens(text)
            source = quoted.group(1) if quoted else (paths[0] if paths else None)
            return None if source is None else ("load_partners_file", {"file": source})
        if pid is None:
            return None
        if re.search(r"\b(remove|delete|drop)\b", lowered):
            return "remove_partner", {"partner_id": pid}
        gps = gps_from(text)
        if gps is not None:
            args = {"partner_id": pid, "lat": gps[0], "lon": gps[1], **orientation_from(text)}
            return "place_partner_gps", {**args, **_tags(text)}
        turned = re.match(rf"\s*turn\b.*?\bby\s+({NUM})\s*degrees\s+(anticlockwise|clockwise)", lowered)
        if turned:
            step = _num(turned.group(1))
            return "turn_partner", {
                "partner_id": pid,
                "by_deg": -step if turned.group(2) == "anticlockwise" else step,
            }
        another = re.match(
            r"\s*turn\b.*?\b(?P<how>to face|the same way as) partner (?P<other>\S+?)\.?\s*$", text, re.I
        )
        if another:
            way = "towards" if another.group("how").lower() == "to face" else "same_as"
            return "turn_partner", {"partner_id": pid, way: another.group("other")}
        if re.match(r"\s*turn\b.*\bto\s+(?:heading|face)\b", lowered) and (aim := orientation_from(text)):
            return "turn_partner", {"partner_id": pid, **aim}
        radial = RADIAL_RE.search(text)
        if radial and re.match(r"\s*move\b", lowered):
            step = _num(radial.group(1))
            return "move_partner", {
                "partner_id": pid,
                "closer_m": step if radial.group(2).lower().startswith(CLOSER_WORDS) else -step,
            }
        offset = offset_from(text)
        if offset is not None and re.match(r"\s*move\b.*\bby\b", lowered):
            return "move_partner", {"partner_id": pid, "ahead_m": offset[0], "left_m": offset[1]}
        ahead, left = offset_axes(text)
        if ahead is not None or left is not None:  # an axis not named is kept (a partner that moves)
            named = {k: _num(v) for k, v in (("ahead_m", ahead), ("left_m", left)) if v is not None}
            return "place_partner_relative", {
                "partner_id": pid,
                **named,
                **orientation_from(text),
                **_tags(text),
            }
        return "locate_partner", {"partner_id": pid}
    if agent == "perspective":
        if pid is None:
            return None
        return "measure_box", {"partner_id": pid, **size_from(text)}
    if agent == "asset_management":
        if pid is None:
            return None
        quoted = re.search(r"'([^']+)'", text)
        if quoted:
            return "choose_asset", {"partner_id": pid, "description": quoted.group(1)}
        if re.search(r"\b(paint|colou?r|recolou?r|make)\b", lowered) and find_colour(
            lowered.replace("partner", "")
        ):
            return "set_colour", {"partner_id": pid, "colour": find_colour(lowered.replace("partner", ""))}
        model = re.search(r"\b(?:use|choose)\s+(?:the\s+|a\s+|an\s+)?(.+?)\s+(?:model|asset)\b", lowered)
        if model:
            return "choose_asset", {"partner_id": pid, "description": model.group(1)}
        return None
    if agent == "view_change":
        return None if pid is None else ("compute_view", {"partner_id": pid})
    if agent == "foreground_rendering":
        if re.search(r"\b(video|movie|clip|animation)\b", lowered):
            fps = re.search(rf"({NUM})\s*(?:fps|frames per second)", lowered)
            return "make_video", ({"fps": _num(fps.group(1))} if fps else {})
        if pid is None:
            return None
        if re.search(r"^\s*render\b", lowered):
            return "render_partners", {"partner_id": pid}
        absolute = re.search(rf"\bopacity\b.*?\bto\s+({NUM})", lowered)
        if absolute:
            return "set_render_style", {"partner_id": pid, "opacity": _num(absolute.group(1))}
        change = re.search(rf"\bmore\s+(transparent|opaque)\b(?:\s+by\s+({NUM}))?", lowered)
        if change:
            amount = float(change.group(2) or 0.2)
            args = {
                "partner_id": pid,
                "opacity_change": _num(-amount if change.group(1) == "transparent" else amount),
            }
            return "set_render_style", args
        if re.search(r"\bfrom the picture\b", lowered):
            return "set_render_style", {"partner_id": pid, "shown": False}
        if re.search(r"\bin the picture again\b", lowered):
            return "set_render_style", {"partner_id": pid, "shown": True}
        if re.search(r"through|see[- ]?through", lowered):
            return "set_render_style", {
                "partner_id": pid,
                "see_through": not re.search(r"\b(no longer|stop|don't|do not)\b", lowered),
            }
        return None
    return None


# ---------------------------------------------------------------------------- the model


def plain_text(text: str) -> str:
    """``text`` as the rules read it: NFKC ("car ３", a full-width digit, is car 3), its lines as
    clauses ("make car 3 red" / "hide car 5" is two commands, not "hide" for both) and each run of
    white space one space (a pasted message's blank lines made some patterns take minutes)."""
    lines = [" ".join(line.split()) for line in unicodedata.normalize("NFKC", text).splitlines()]
    out = ""
    for line in filter(None, lines):
        out += (" " if out[-1] in ".,;:!?" else ", ") + line if out else line
    return out


def _conversation(messages: Sequence[BaseMessage]) -> list[BaseMessage]:
    return [m for m in messages if not isinstance(m, SystemMessage)]


class RulesChatModel(BaseChatModel):
    """Deterministic offline tool-calling chat model (see the module docstring)."""

    @property
    def _llm_type(self) -> str:
        return "chatstitch-rules"

    @property
    def _identifying_params(self) -> dict[str, Any]:
        return {"model": "rules"}

    def bind_tools(self, tools: Sequence[Any], **kwargs: Any):
        return self.bind(tools=[convert_to_openai_tool(t) for t in tools], **kwargs)

    def _generate(
        self,
        messages: list[BaseMessage],
        stop: list[str] | None = None,
        run_manager: CallbackManagerForLLMRun | None = None,
        **kwargs: Any,
    ) -> ChatResult:
        tools = kwargs.get("tools") or []
        names = {t.get("function", {}).get("name") for t in tools}
        message = self.respond(messages, names)
        return ChatResult(generations=[ChatGeneration(message=message)])

    def respond(self, messages: Sequence[BaseMessage], names: set[str]) -> AIMessage:
        ctx = parse_context(messages)
        conversation = _conversation(messages)
        if conversation and isinstance(conversation[-1], ToolMessage):
            last = conversation[-1]
            if getattr(last, "status", "success") == "error":
                return AIMessage(content=f"I cannot do that: {str(last.content).splitlines()[0]}")
            return AIMessage(content="Done.")
        agent = next((AGENT_BY_TOOL[n] for n in names if n in AGENT_BY_TOOL), None)
        humans = [m for m in conversation if isinstance(m, HumanMessage)]
        if not humans:
            return AIMessage(content="Nothing to do.")
        if agent == "task_management":
            forced: list[str] = []
            command = str(humans[0].content)
            if len(humans) > 1:  # [command, question, answer]: the answer names the partner
                answer = plain_text(str(humans[-1].content))
                if NEW_COMMAND_RE.match(answer):  # "make it red" -> which? -> "remove car 1": a new command
                    fresh = _Planner(ctx).plan(answer)
                    if _called(fresh) == "plan_tasks":
                        return fresh  # (else the answer names the partner: "paint car 2")
                    asks = fresh.tool_calls[0]["args"] if _called(fresh) == "ask_user" else None
                    if asks and PLACE_QUESTION_RE.match(asks["question"]):  # its own "how far?"
                        carried = f"{asks['question']} (for {answer!r})"
                        return (
                            _answer("ask_user", {**asks, "question": carried})
                            if len(carried) <= 300
                            else fresh
                        )
                if HISTORY_RE.fullmatch(answer.lower()):  # most likely "never mind", so nothing is undone
                    last = ctx.get("last_change")
                    return _reply(
                        f"OK, I dropped {command[:80]!r}; nothing was changed. Say 'undo' again to take back "
                        + (f"the last change ({last})." if last else "the last change.")
                    )
                if QUESTION_START_RE.match(
                    answer
                ):  # "what partners are there?": answered, the command dropped
                    return _Planner(ctx).plan(answer)
                asked = [m for m in conversation if isinstance(m, AIMessage)]
                question = str(asked[-1].content) if asked else ""
                if carried := CARRIED_RE.match(question) or PLACE_CARRIED_RE.search(question):
                    command = carried.group("command")  # an answer's own command, asked about in turn
                if PLACE_QUESTION_RE.match(question):  # "How far, and which way?" -> "20 m ahead"
                    return placed_by_answer(ctx, command, answer)
                forced = resolve_answer(answer, ctx, question)
                if not forced and NOTHING_RE.match(answer):
                    return _reply("OK, nothing was changed.")
                if not forced:
                    return _reply(
                        f"I still do not know which partner you mean by {answer!r}; nothing was changed."
                    )
            return _Planner(ctx, forced).plan(command)
        if agent is None:
            return AIMessage(content="I have no tool for that.")
        call = specialist_call(agent, str(humans[-1].content), ctx)
        if call is None:
            return AIMessage(content=f"I cannot turn {str(humans[-1].content)!r} into a tool call.")
        name, args = call
        if name not in names:
            return AIMessage(content=f"I would need the tool {name}, which I do not have.")
        return _answer(name, args)
