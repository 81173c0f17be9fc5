<?xml version="1.0" encoding="utf-8"?>
<!-- A lighting rig over the stage of stage.xml: 40 fixtures in one quadrig emitter (front-of-house
     truss, back truss, side booms, cyclorama wash, two specials and two top lights), every analytic
     profile. The rig chooses one fixture per shadow ray with its light tree.
     Units: metres; z is up; the audience looks along +y.
     quadspot render scenes/rig.xml -o out/rig.exr [-D spp=256 -D resx=960 -D resy=540] -->
<scene version="3.0.0">
    <default name="spp" value="64"/>
    <default name="resx" value="640"/>
    <default name="resy" value="360"/>
    <default name="max_depth" value="3"/>
    <default name="sampler" value="tree"/>

    <integrator type="path">
        <integer name="max_depth" value="$max_depth"/>
    </integrator>

    <sensor type="perspective">
        <float name="fov" value="42"/>
        <string name="fov_axis" value="x"/>
        <transform name="to_world">
            <lookat origin="0, -11, 3.6" target="0, 1, 1.2" up="0, 0, 1"/>
        </transform>
        <sampler type="independent">
            <integer name="sample_count" value="$spp"/>
        </sampler>
        <film type="hdrfilm">
            <integer name="width" value="$resx"/>
            <integer name="height" value="$resy"/>
            <rfilter type="gaussian"/>
        </film>
    </sensor>

    <!-- The rig: each nested quadspot takes exactly the parameters of a standalone one; W/sr on the axis. -->
    <emitter type="quadrig" id="rig">
        <string name="sampler" value="$sampler"/>
        <emitter type="quadspot" name="foh1">
            <float name="field_angle" value="26"/>
            <rgb name="intensity" value="150, 128, 100"/>
            <transform name="to_world"><lookat origin="-4.5, -5, 6.5" target="-2.475, 0.4, 1.2" up="0, 0, 1"/></transform>
        </emitter>
        <emitter type="quadspot" name="foh2">
            <float name="field_angle" value="26"/>
            <rgb name="intensity" value="150, 128, 100"/>
            <transform name="to_world"><lookat origin="-3.5, -5, 6.5" target="-1.925, 1.6, 1.2" up="0, 0, 1"/></transform>
        </emitter>
        <emitter type="quadspot" name="foh3">
            <float name="field_angle" value="26"/>
            <rgb name="intensity" value="150, 128, 100"/>
            <transform name="to_world"><lookat origin="-2.5, -5, 6.5" target="-1.375, 0.4, 1.2" up="0, 0, 1"/></transform>
        </emitter>
        <emitter type="quadspot" name="foh4">
            <float name="field_angle" value="26"/>
            <rgb name="intensity" value="150, 128, 100"/>
            <transform name="to_world"><lookat origin="-1.5, -5, 6.5" target="-0.825, 1.6, 1.2" up="0, 0, 1"/></transform>
        </emitter>
        <emitter type="quadspot" name="foh5">
            <float name="field_angle" value="26"/>
            <rgb name="intensity" value="150, 128, 100"/>
            <transform name="to_world"><lookat origin="-0.5, -5, 6.5" target="-0.275, 0.4, 1.2" up="0, 0, 1"/></transform>
        </emitter>
        <emitter type="quadspot" name="foh6">
            <float name="field_angle" value="26"/>
            <rgb name="intensity" value="150, 128, 100"/>
            <transform name="to_world"><lookat origin="0.5, -5, 6.5" target="0.275, 1.6, 1.2" up="0, 0, 1"/></transform>
        </emitter>
        <emitter type="quadspot" name="foh7">
            <float name="field_angle" value="26"/>
            <rgb name="intensity" value="150, 128, 100"/>
            <transform name="to_world"><lookat origin="1.5, -5, 6.5" target="0.825, 0.4, 1.2" up="0, 0, 1"/></transform>
        </emitter>
        <emitter type="quadspot" name="foh8">
            <float name="field_angle" value="26"/>
            <rgb name="intensity" value="150, 128, 100"/>
            <transform name="to_world"><lookat origin="2.5, -5, 6.5" target="1.375, 1.6, 1.2" up="0, 0, 1"/></transform>
        </emitter>
        <emitter type="quadspot" name="foh9">
            <float name="field_angle" value="26"/>
            <rgb name="intensity" value="150, 128, 100"/>
            <transform name="to_world"><lookat origin="3.5, -5, 6.5" target="1.925, 0.4, 1.2" up="0, 0, 1"/></transform>
        </emitter>
        <emitter type="quadspot" name="foh10">
            <float name="field_angle" value="26"/>
            <rgb name="intensity" value="150, 128, 100"/>
            <transform name="to_world"><lookat origin="4.5, -5, 6.5" target="2.475, 1.6, 1.2" up="0, 0, 1"/></transform>
        </emitter>
        <emitter type="quadspot" name="back1">
            <string name="profile" value="hard"/>
            <float name="beam_angle" value="30"/>
            <rgb name="intensity" value="170, 110, 40"/>
            <transform name="to_world"><lookat origin="-3.5, 4.2, 6.5" target="-2.45, 0.6, 0" up="0, 0, 1"/></transform>
        </emitter>
        <emitter type="quadspot" name="back2">
            <string name="profile" value="hard"/>
            <float name="beam_angle" value="30"/>
            <rgb name="intensity" value="40, 60, 160"/>
            <transform name="to_world"><lookat origin="-2.5, 4.2, 6.5" target="-1.75, 0.6, 0" up="0, 0, 1"/></transform>
        </emitter>
        <emitter type="quadspot" name="back3">
            <string name="profile" value="hard"/>
            <float name="beam_angle" value="30"/>
            <rgb name="intensity" value="170, 110, 40"/>
            <transform name="to_world"><lookat origin="-1.5, 4.2, 6.5" target="-1.05, 0.6, 0" up="0, 0, 1"/></transform>
        </emitter>
        <emitter type="quadspot" name="back4">
            <string name="profile" value="hard"/>
            <float name="beam_angle" value="30"/>
            <rgb name="intensity" value="40, 60, 160"/>
            <transform name="to_world"><lookat origin="-0.5, 4.2, 6.5" target="-0.35, 0.6, 0" up="0, 0, 1"/></transform>
        </emitter>
        <emitter type="quadspot" name="back5">
            <string name="profile" value="hard"/>
            <float name="beam_angle" value="30"/>
            <rgb name="intensity" value="170, 110, 40"/>
            <transform name="to_world"><lookat origin="0.5, 4.2, 6.5" target="0.35, 0.6, 0" up="0, 0, 1"/></transform>
        </emitter>
        <emitter type="quadspot" name="back6">
            <string name="profile" value="hard"/>
            <float name="beam_angle" value="30"/>
            <rgb name="intensity" value="40, 60, 160"/>
            <transform name="to_world"><lookat origin="1.5, 4.2, 6.5" target="1.05, 0.6, 0" up="0, 0, 1"/></transform>
        </emitter>
        <emitter type="quadspot" name="back7">
            <string name="profile" value="hard"/>
            <float name="beam_angle" value="30"/>
            <rgb name="intensity" value="170, 110, 40"/>
            <transform name="to_world"><lookat origin="2.5, 4.2, 6.5" target="1.75, 0.6, 0" up="0, 0, 1"/></transform>
        </emitter>
        <emitter type="quadspot" name="back8">
            <string name="profile" value="hard"/>
            <float name="beam_angle" value="30"/>
            <rgb name="intensity" value="40, 60, 160"/>
            <transform name="to_world"><lookat origin="3.5, 4.2, 6.5" target="2.45, 0.6, 0" up="0, 0, 1"/></transform>
        </emitter>
        <emitter type="quadspot" name="boom_l1a">
            <string name="profile" value="linear"/>
            <float name="beam_angle" value="20"/>
            <float name="field_angle" value="32"/>
            <rgb name="intensity" value="70, 60, 90"/>
            <transform name="to_world"><lookat origin="-5.8, -1, 1" target="2.03, -0.7, 1" up="0, 0, 1"/></transform>
        </emitter>
        <emitter type="quadspot" name="boom_l1b">
            <string name="profile" value="linear"/>
            <float name="beam_angle" value="20"/>
            <float name="field_angle" value="32"/>
            <rgb name="intensity" value="70, 60, 90"/>
            <transform name="to_world"><lookat origin="-5.8, -1, 2.2" target="2.03, -0.7, 1" up="0, 0, 1"/></transform>
        </emitter>
        <emitter type="quadspot" name="boom_l2a">
            <string name="profile" value="linear"/>
            <float name="beam_angle" value="20"/>
            <float name="field_angle" value="32"/>
            <rgb name="intensity" value="70, 60, 90"/>
            <transform name="to_world"><lookat origin="-5.8, 1.5, 1" target="2.03, 1.8, 1" up="0, 0, 1"/></transform>
        </emitter>
        <emitter type="quadspot" name="boom_l2b">
            <string name="profile" value="linear"/>
            <float name="beam_angle" value="20"/>
            <float name="field_angle" value="32"/>
            <rgb name="intensity" value="70, 60, 90"/>
            <transform name="to_world"><lookat origin="-5.8, 1.5, 2.2" target="2.03, 1.8, 1" up="0, 0, 1"/></transform>
        </emitter>
        <emitter type="quadspot" name="boom_l3a">
            <string name="profile" value="linear"/>
            <float name="beam_angle" value="20"/>
            <float name="field_angle" value="32"/>
            <rgb name="intensity" value="70, 60, 90"/>
            <transform name="to_world"><lookat origin="-5.8, 3.5, 1" target="2.03, 3.8, 1" up="0, 0, 1"/></transform>
        </emitter>
        <emitter type="quadspot" name="boom_l3b">
            <string name="profile" value="linear"/>
            <float name="beam_angle" value="20"/>
            <float name="field_angle" value="32"/>
            <rgb name="intensity" value="70, 60, 90"/>
            <transform name="to_world"><lookat origin="-5.8, 3.5, 2.2" target="2.03, 3.8, 1" up="0, 0, 1"/></transform>
        </emitter>
        <emitter type="quadspot" name="boom_r1a">
            <string name="profile" value="linear"/>
            <float name="beam_angle" value="20"/>
            <float name="field_angle" value="32"/>
            <rgb name="intensity" value="90, 80, 60"/>
            <transform name="to_world"><lookat origin="5.8, -1, 1" target="-2.03, -0.7, 1" up="0, 0, 1"/></transform>
        </emitter>
        <emitter type="quadspot" name="boom_r1b">
            <string name="profile" value="linear"/>
            <float name="beam_angle" value="20"/>
            <float name="field_angle" value="32"/>
            <rgb name="intensity" value="90, 80, 60"/>
            <transform name="to_world"><lookat origin="5.8, -1, 2.2" target="-2.03, -0.7, 1" up="0, 0, 1"/></transform>
        </emitter>
        <emitter type="quadspot" name="boom_r2a">
            <string name="profile" value="linear"/>
            <float name="beam_angle" value="20"/>
            <float name="field_angle" value="32"/>
            <rgb name="intensity" value="90, 80, 60"/>
            <transform name="to_world"><lookat origin="5.8, 1.5, 1" target="-2.03, 1.8, 1" up="0, 0, 1"/></transform>
        </emitter>
        <emitter type="quadspot" name="boom_r2b">
            <string name="profile" value="linear"/>
            <float name="beam_angle" value="20"/>
            <float name="field_angle" value="32"/>
            <rgb name="intensity" value="90, 80, 60"/>
            <transform name="to_world"><lookat origin="5.8, 1.5, 2.2" target="-2.03, 1.8, 1" up="0, 0, 1"/></transform>
        </emitter>
        <emitter type="quadspot" name="boom_r3a">
            <string name="profile" value="linear"/>
            <float name="beam_angle" value="20"/>
            <float name="field_angle" value="32"/>
            <rgb name="intensity" value="90, 80, 60"/>
            <transform name="to_world"><lookat origin="5.8, 3.5, 1" target="-2.03, 3.8, 1" up="0, 0, 1"/></transform>
        </emitter>
        <emitter type="quadspot" name="boom_r3b">
            <string name="profile" value="linear"/>
            <float name="beam_angle" value="20"/>
            <float name="field_angle" value="32"/>
            <rgb name="intensity" value="90, 80, 60"/>
            <transform name="to_world"><lookat origin="5.8, 3.5, 2.2" target="-2.03, 3.8, 1" up="0, 0, 1"/></transform>
        </emitter>
        <emitter type="quadspot" name="cyc1">
            <string name="profile" value="warn"/>
            <float name="field_angle" value="70"/>
            <rgb name="intensity" value="6, 10, 28"/>
            <transform name="to_world"><lookat origin="-5, 3, 6.8" target="-5, 5, 2.2" up="0, 0, 1"/></transform>
        </emitter>
        <emitter type="quadspot" name="cyc2">
            <string name="profile" value="warn"/>
            <float name="field_angle" value="70"/>
            <rgb name="intensity" value="6, 10, 28"/>
            <transform name="to_world"><lookat origin="-3, 3, 6.8" target="-3, 5, 2.2" up="0, 0, 1"/></transform>
        </emitter>
        <emitter type="quadspot" name="cyc3">
            <string name="profile" value="warn"/>
            <float name="field_angle" value="70"/>
            <rgb name="intensity" value="6, 10, 28"/>
            <transform name="to_world"><lookat origin="-1, 3, 6.8" target="-1, 5, 2.2" up="0, 0, 1"/></transform>
        </emitter>
        <emitter type="quadspot" name="cyc4">
            <string name="profile" value="warn"/>
            <float name="field_angle" value="70"/>
            <rgb name="intensity" value="6, 10, 28"/>
            <transform name="to_world"><lookat origin="1, 3, 6.8" target="1, 5, 2.2" up="0, 0, 1"/></transform>
        </emitter>
        <emitter type="quadspot" name="cyc5">
            <string name="profile" value="warn"/>
            <float name="field_angle" value="70"/>
            <rgb name="intensity" value="6, 10, 28"/>
            <transform name="to_world"><lookat origin="3, 3, 6.8" target="3, 5, 2.2" up="0, 0, 1"/></transform>
        </emitter>
        <emitter type="quadspot" name="cyc6">
            <string name="profile" value="warn"/>
            <float name="field_angle" value="70"/>
            <rgb name="intensity" value="6, 10, 28"/>
            <transform name="to_world"><lookat origin="5, 3, 6.8" target="5, 5, 2.2" up="0, 0, 1"/></transform>
        </emitter>
        <emitter type="quadspot" name="special1">
            <string name="profile" value="dual"/>
            <float name="beam_angle" value="10"/>
            <float name="field_angle" value="22"/>
            <rgb name="intensity" value="300, 280, 250"/>
            <transform name="to_world"><lookat origin="-1, -5, 6.8" target="0, 0.5, 1" up="0, 0, 1"/></transform>
        </emitter>
        <emitter type="quadspot" name="special2">
            <string name="profile" value="dual"/>
            <float name="beam_angle" value="10"/>
            <float name="field_angle" value="22"/>
            <rgb name="intensity" value="300, 280, 250"/>
            <transform name="to_world"><lookat origin="1.5, -5, 6.8" target="1.7, 1.8, 1" up="0, 0, 1"/></transform>
        </emitter>
        <emitter type="quadspot" name="top1">
            <string name="profile" value="smoothstep"/>
            <float name="beam_angle" value="30"/>
            <float name="field_angle" value="36"/>
            <rgb name="intensity" value="80, 70, 60"/>
            <transform name="to_world"><lookat origin="-1.5, 1, 7" target="-1.5, 1, 0" up="0, 1, 0"/></transform>
        </emitter>
        <emitter type="quadspot" name="top2">
            <string name="profile" value="smoothstep"/>
            <float name="beam_angle" value="30"/>
            <float name="field_angle" value="36"/>
            <rgb name="intensity" value="80, 70, 60"/>
            <transform name="to_world"><lookat origin="1.5, 1, 7" target="1.5, 1, 0" up="0, 1, 0"/></transform>
        </emitter>
    </emitter>

    <bsdf type="diffuse" id="boards">
        <rgb name="reflectance" value="0.22, 0.17, 0.13"/>
    </bsdf>
    <bsdf type="diffuse" id="cyc_cloth">
        <rgb name="reflectance" value="0.75, 0.75, 0.78"/>
    </bsdf>
    <bsdf type="diffuse" id="costume">
        <rgb name="reflectance" value="0.55, 0.15, 0.12"/>
    </bsdf>
    <bsdf type="diffuse" id="costume2">
        <rgb name="reflectance" value="0.15, 0.3, 0.5"/>
    </bsdf>
    <bsdf type="diffuse" id="skin">
        <rgb name="reflectance" value="0.7, 0.5, 0.4"/>
    </bsdf>
    <bsdf type="roughplastic" id="prop">
        <rgb name="diffuse_reflectance" value="0.6, 0.55, 0.2"/>
        <float name="alpha" value="0.2"/>
    </bsdf>

    <!-- Stage floor, 12 m x 8 m, and the cyclorama 4 m upstage of centre. -->
    <shape type="rectangle">
        <transform name="to_world">
            <scale x="6" y="4"/>
            <translate y="1"/>
        </transform>
        <ref id="boards"/>
    </shape>
    <shape type="rectangle">
        <transform name="to_world">
            <scale x="6" y="3"/>
            <rotate x="1" angle="90"/>
            <translate y="5" z="3"/>
        </transform>
        <ref id="cyc_cloth"/>
    </shape>

    <!-- Actor stand-ins: a body (cylinder) and a head (sphere). -->
    <shape type="cylinder">
        <point name="p0" x="0" y="0.5" z="0"/>
        <point name="p1" x="0" y="0.5" z="1.5"/>
        <float name="radius" value="0.22"/>
        <ref id="costume"/>
    </shape>
    <shape type="disk"> <!-- the cylinder's top cap (Mitsuba's cylinder is open) -->
        <transform name="to_world">
            <scale value="0.22"/>
            <translate x="0" y="0.5" z="1.5"/>
        </transform>
        <ref id="costume"/>
    </shape>
    <shape type="sphere">
        <point name="center" x="0" y="0.5" z="1.63"/>
        <float name="radius" value="0.15"/>
        <ref id="skin"/>
    </shape>
    <shape type="cylinder">
        <point name="p0" x="1.7" y="1.8" z="0"/>
        <point name="p1" x="1.7" y="1.8" z="1.4"/>
        <float name="radius" value="0.2"/>
        <ref id="costume2"/>
    </shape>
    <shape type="disk"> <!-- the cylinder's top cap (Mitsuba's cylinder is open) -->
        <transform name="to_world">
            <scale value="0.2"/>
            <translate x="1.7" y="1.8" z="1.4"/>
        </transform>
        <ref id="costume2"/>
    </shape>
    <shape type="sphere">
        <point name="center" x="1.7" y="1.8" z="1.52"/>
        <float name="radius" value="0.14"/>
        <ref id="skin"/>
    </shape>
    <!-- A riser and a ball. -->
    <shape type="cube">
        <transform name="to_world">
            <scale x="0.7" y="0.5" z="0.25"/>
            <translate x="-1.9" y="1.4" z="0.25"/>
        </transform>
        <ref id="prop"/>
    </shape>
    <shape type="sphere">
        <point name="center" x="-1.0" y="-0.6" z="0.35"/>
        <float name="radius" value="0.35"/>
        <ref id="prop"/>
    </shape>
</scene>
