<ParameterList name="FracH2">
  <ParameterList name="Discretization">
    <Parameter name="Alpha" type="double" value="1.5"/>
    <Parameter name="Alpha" type="double" value="1.1"/>
  </ParameterList>
</ParameterList>
