description: Empty, blank and nonsense messages change nothing and say what the assistant can do.
turns:
  - user: ""
    expect:
      reply: [command]
      scene_unchanged: true
      error: false
  - user: "   "
    expect:
      reply: [command]
  - user: asdf qwerty zxcv
    calls:
      - {tool: reply, args: {text: "~I did not understand 'asdf qwerty zxcv'. I can stitch"}}
    expect:
      reply: [did not understand, stitch]
      scene_unchanged: true
  - user: hello
    calls:
      - {tool: reply, args: {text: "~Hello! I can stitch"}}
    expect:
      reply: [hello]
  - user: help
    calls:
      - {tool: reply, args: {text: "~I can stitch a rig"}}
    expect:
      reply: [stitch]
  - user: make it blue
    calls:
      - {tool: reply, args: {text: "~There are no partners yet to paint"}}
    expect:
      reply: [no partners]
      scene_unchanged: true
