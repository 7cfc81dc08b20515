<!-- The paper's §5.2.1 Case 2 pseudo-transient run: explicit Euler with dt = 2.5e-3 to
     t = 64 (25,600 steps) of dU/dt = A U - q on (-4,4)^2, recording the relative change
     (25) of u at the origin.  The paper uses Nx = 161 with the H2 operator; this file
     uses Nx = 41 with the dense operator so that it runs in minutes. -->
<ParameterList name="FracH2">
  <Parameter name="Problem" type="string" value="Case 2 transient"/>
  <ParameterList name="Discretization">
    <Parameter name="Alpha" type="double" value="1.5"/>
    <Parameter name="Nx" type="int" value="41"/>
  </ParameterList>
  <ParameterList name="Case 2 transient">
    <Parameter name="Final time" type="double" value="64.0"/>
    <Parameter name="Time step" type="double" value="0.0025"/>
    <Parameter name="History interval" type="int" value="100"/>
    <Parameter name="History file" type="string" value="case2-transient-history.csv"/>
  </ParameterList>
  <ParameterList name="Output">
    <Parameter name="Summary file" type="string" value="case2-transient-summary.json"/>
    <Parameter name="Profile file" type="string" value="case2-transient-profile.csv"/>
    <Parameter name="VTK file" type="string" value="case2-transient-field.vtk"/>
    <Parameter name="PNG file" type="string" value="case2-transient-field.png"/>
  </ParameterList>
</ParameterList>
