description: The paper's example command, a partner by GPS, heading and size, marked and boxed.
turns:
  - user: Stitch the surround view from the sample street
    calls:
      - {tool: plan_tasks, args: {tasks: [{agent: background_stitching}]}}
      - {tool: stitch_surround_view, args: {rig: street}}
  - user: "Partner car 7 is a red SUV at 39.95712, 116.31071, heading 92 degrees, 4.7 by 1.9 by 1.7 metres: mark it and box it"
    calls:
      - tool: plan_tasks
        args:
          tasks:
            - {agent: relative_pose, partner_id: "7"}
            - {agent: perspective, partner_id: "7"}
            - {agent: asset_management, partner_id: "7"}
      - tool: place_partner_gps
        args: {partner_id: "7", lat: 39.95712, lon: 116.31071, heading_deg: 92, category: suv, colour: red}
      - tool: measure_box
        args: {partner_id: "7", length_m: 4.7, width_m: 1.9, height_m: 1.7}
      - tool: choose_asset
        args: {partner_id: "7", description: red SUV}
    expect:
      executed: [place_partner_gps, measure_box, choose_asset]
      partner_ids: ["7"]
      partners:
        "7": {category: suv, color: red, asset: suv, marked: true, boxed: true, length_m: 4.7, width_m: 1.9,
              height_m: 1.7, heading_deg: 92, bbox: not_null}
      focus: "7"
      artifacts: [panorama, composite]
      reply: [car 7, boxed]
  - user: Car 3 is a silver hatchback at 39.9571 N 116.31084 E heading 277 degrees
    calls:
      - tool: plan_tasks
        args: {tasks: [{agent: relative_pose, partner_id: "3"}, {agent: perspective, partner_id: "3"}, {agent: asset_management, partner_id: "3"}]}
      - {tool: place_partner_gps, args: {partner_id: "3", lat: 39.9571, lon: 116.31084, heading_deg: 277, category: hatchback, colour: silver}}
      - {tool: measure_box, args: {partner_id: "3"}}
      - {tool: choose_asset, args: {partner_id: "3", description: silver hatchback}}
    expect:
      executed: [place_partner_gps, measure_box, choose_asset]
      partner_ids: ["7", "3"]
      partners:
        "3": {asset: hatchback, color: silver, visible: true, pixel: not_null, boxed: true}
